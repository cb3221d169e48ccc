//! End-to-end tests that drive the real `flow` binary (one test target, ripgrep style).
#![allow(clippy::unwrap_used)]

mod cli;
