//! Small neural networks on ndarray (f64): dense layers, ReLU/GELU, softmax and losses,
//! backpropagation and Adam, plus the glue from datasets to training rows and from
//! trained networks to [`crate::data::Policy`] artifacts.
//!
//! - [`Mlp`] of [`Dense`] layers (`w: (out, in)`, `b: (out,)`); batches are `(n, in)` rows.
//! - [`Scratch`] holds every activation and gradient of one network for the largest batch;
//!   allocate it once per training run, then [`Mlp::forward`] / [`Mlp::backward`] and
//!   [`Adam::step`] run without allocating.
//! - [`Transitions`] flattens a dataset; [`shuffle`] gives seeded minibatch orders.
//! - [`InputIds`] and [`DistinctBatch`] run a batch's forward and backward pass once per
//!   distinct input (observation) and sum the per-row loss gradients onto it.
//! - [`obs_features`] encodes tabular observations; [`tabulate`] turns a network into a
//!   [`crate::data::Policy::Table`], [`Mlp::to_network_policy`] into plain data.

mod adam;
pub mod count;
mod distinct;
mod export;
mod features;
mod loss;
mod mlp;
mod transitions;

pub use adam::Adam;
pub use distinct::{DistinctBatch, InputIds};
pub use export::{obs_feature_matrix, table_policy, tabulate, tabulate_probs};
pub use features::{feature_dim, obs_features};
pub use loss::{
    cross_entropy, log_softmax_rows, masked_log_softmax_row, mse, softmax_row, softmax_rows,
};
pub use mlp::{Dense, Mlp, Scratch, gelu, gelu_grad};
pub use transitions::{Transitions, gather_rows, shuffle};
