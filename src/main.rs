//! `flow`: run Split-Select-Retrain pipelines on a content-hashed, caching task graph.

mod cli;
mod clock;
mod commands;
mod exit_code;
mod logging;
mod progress;
mod term;

fn main() {
    std::process::exit(commands::main());
}
