//! Tests of the `flow` binary, each in a temporary directory with `FLOW_*` cleared.

mod algorithms;
mod bad_yaml;
mod bvft;
mod checks;
mod command;
mod continuous;
mod continuous_command;
mod env;
mod everyday;
mod figure;
mod gc;
mod mixture;
mod newuser;
mod output;
mod pipelines;
mod readme;
mod reliability;
mod report;
mod run;
mod safety;
mod shipped;
mod sittings;
mod slurm;
mod util;
mod waves;
mod why;
