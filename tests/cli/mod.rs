//! Tests of the `flow` binary, each in a temporary directory with `FLOW_*` cleared.

mod algorithms;
mod bad_yaml;
mod command;
mod env;
mod pipelines;
mod run;
mod shipped;
mod util;
