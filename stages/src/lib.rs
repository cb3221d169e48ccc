//! The SSR stages and the RL code they run.
//!
//! Numeric modules know nothing of the engine: [`data`] (datasets and policies),
//! [`sim`] (Sepsis, TutorBot and chain simulators, exact values), [`nn`] (small networks
//! on ndarray), [`algo`] (the offline RL algorithms), [`ope`] (off-policy estimators and
//! the BCa bootstrap) and [`select`] (selection procedures and their quality measures).
//! Only [`stage`] adapts them to the engine's `TaskKind` trait, and [`pipeline`] expands a
//! pipeline file into the engine's task graph.

#[macro_use]
mod names;

pub mod algo;
pub mod data;
mod error;
pub mod nn;
pub mod ope;
pub mod pipeline;
pub mod python;
pub mod select;
pub mod sim;
pub mod stage;
#[cfg(test)]
pub(crate) mod testutil;

pub use error::{Error, Result};
pub use names::{Named, UnknownName};
