//! Documented exit codes.

/// Everything ran.
pub const OK: i32 = 0;
/// At least one task failed, `flow verify` found corrupt artifacts, or stdout could not be
/// written (a closed pipe is not a failure).
pub const TASKS_FAILED: i32 = 1;
/// Bad input: pipeline file, data file or command-line flags. Nothing was written.
pub const BAD_INPUT: i32 = 2;
/// Interrupted by Ctrl-C; finished tasks are cached and the next run resumes.
pub const INTERRUPTED: i32 = 130;
