//! `flow`: run Split-Select-Retrain pipelines on a content-hashed, caching task graph.

mod cli;
mod commands;
mod exit_code;
mod reporter;

fn main() {
    std::process::exit(commands::main());
}
