//! The Slurm executor: the same task graph, run as `sbatch` job arrays on a cluster whose
//! nodes share the cache directory.
//!
//! # Brief overview
//! - [`SlurmExecutor`] (`coordinator.rs`) is the coordinator: it plans, claims and
//!   submits ready tasks, polls the queue, records results and journals job ids in the
//!   index. It is the only process that opens the index.
//! - [`run_worker`] (`worker.rs`) is what a job runs (`flow worker KEY`): it reads the
//!   task's [`TaskDescription`], computes it with the engine's [`crate::Runner`], stores
//!   the artifact and writes a [`Marker`] last.
//! - `files.rs` is the protocol between the two, as files under `<cache>/slurm/`;
//!   `queue.rs` the Slurm commands and states; `config.rs` the settings, each defined once
//!   ([`ExecutorSettings`]: the pipeline file's `executor:` section and `flow run`'s flags).
//!
//! A task a stage asks for at run time (a retrain's training on all data) is not computed
//! inside the asking job: the worker hands it back in its marker, the coordinator runs it
//! as a job of its own (or finds it cached) and then submits the asking task again with
//! that artifact in its description. Each task is computed by exactly one job.

// First: `overlay!` is in scope only in the modules declared after it.
#[macro_use]
mod overlay;

mod config;
mod coordinator;
mod files;
mod queue;
mod worker;

pub use config::{
    DEFAULT_RESOURCES, ExecutorKind, ExecutorSettings, FILE_ONLY, MAX_ARRAY_SIZE, MAX_CPUS,
    MAX_JOBS, MAX_RETRIES, Overlay, Resources, SlurmConfig,
};
pub use coordinator::SlurmExecutor;
pub use files::{Marker, NeededTask, Outcome, SlurmDir, TaskDescription};
pub use queue::{JobState, Terminal, parse_state};
pub use worker::run_worker;
