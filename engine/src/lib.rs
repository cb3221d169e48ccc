//! The workflow engine: pipeline files in, a content-hashed task graph out, run by an
//! executor against a [`flow_cache::Cache`]. It knows nothing of RL: stages are plugged in
//! through the [`TaskKind`] trait.
//!
//! # Brief overview
//! Data flow: YAML -> (a domain crate's spec type, loaded with [`spec::load_yaml`]) ->
//! [`TaskSpec`]s -> [`Dag`] -> [`Plan`] -> [`Executor`] -> cache.
//! - A task's [`TaskKey`] is blake3 over its [`Fingerprint`]: stage kind, the stage's
//!   implementation version, canonical parameters ([`canon`]) and its inputs' keys. Never
//!   a path, a run id or a time.
//! - A task's randomness is a ChaCha stream seeded from its key ([`TaskContext::rng`]), so
//!   outputs do not depend on thread count, scheduling order or machine.
//! - [`Runner::ensure`] computes one task if it is not cached: claim in the index, load
//!   inputs, run the stage, store the artifact (write-sync-rename), record. The
//!   [`LocalExecutor`] drives it from a pool of threads; a `flow worker` process can drive
//!   it from just a key and the cache directory.
//!
//! ```
//! use flow_engine::{Fingerprint, TaskSpec};
//! let a = TaskSpec::new(Fingerprint::new("split", "1", serde_json::json!({"k": 1}), vec![]), "split 1");
//! let b = TaskSpec::new(Fingerprint::new("split", "1", serde_json::json!({"k": 1}), vec![]), "other label");
//! assert_eq!(a.key(), b.key()); // labels are not part of identity
//! ```

#![warn(missing_docs)]

mod artifact;
pub mod canon;
mod canon_ser;
mod context;
mod counts;
mod dag;
mod decoded;
mod dep;
mod error;
mod events;
mod executor;
mod fingerprint;
mod kind;
mod params;
mod plan;
mod registry;
mod runner;
pub mod slurm;
pub mod spec;
pub mod why;

pub use artifact::{Artifact, Bytes, Json};
pub use context::TaskContext;
pub use counts::StageCounts;
pub use dag::Dag;
pub use error::{Error, Result, StageError};
pub use events::{Event, NullReporter, Reporter};
pub use executor::{Executor, LocalExecutor, LocalExecutorBuilder, RunSummary};
pub use fingerprint::{Fingerprint, TaskSpec};
pub use flow_cache::{Cache, KeySet, TaskKey};
pub use kind::{Dep, Inputs, KeyReader, Task, TaskKind, TaskTemplate};
pub use params::Params;
pub use plan::{Plan, PlanCounts, PlanEntry, StageStatus, TaskStatus};
pub use registry::StageRegistry;
pub use runner::{Outcome, Runner, Stop};
