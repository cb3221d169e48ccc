//! Logged offline-RL data and policies: the plain types every numeric module shares.
//!
//! A [`Dataset`] is a list of [`Trajectory`]s of [`Step`]s; a [`Policy`] gives action
//! probabilities for any observation. Both serialise to JSON artifacts.

pub mod categorical;
pub mod csv;
mod dataset;
pub mod episodes;
pub mod npz;
mod policy;
mod stats;

pub use dataset::{Dataset, DomainKind, Step, Trajectory};
pub use episodes::Episodes;
pub use policy::{Activation, DenseLayer, NetworkPolicy, Policy, PolicyError};
pub use stats::DatasetStats;
