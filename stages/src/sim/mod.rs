//! Simulators and true values.
//!
//! - [`sepsis`]: the Sepsis simulator with diabetes (full 1440 states, 144 observations),
//!   its exact sparse model, the optimal and behaviour policies, exact values and seeded
//!   data.
//! - [`tutorbot`]: the TutorBot student simulator (continuous features, rollout values).
//! - [`chain`]: the chain MDP of Theorem 1 and the single-split failure probability.
//!
//! The free functions re-exported here ([`exact_value`], [`sample`], [`rollout_value`],
//! [`true_value`]) are what the command line and the truth stage call. All randomness
//! comes from ChaCha streams derived from a seed and the trajectory index, so results do
//! not depend on the thread count.

pub mod chain;
pub mod sepsis;
mod truth;
pub mod tutorbot;

pub use truth::{NamedPolicy, Truth, exact_value, named_policy, rollout_value, sample, true_value};
