//! `pois`, `bc_pois`, `bc_mini_pois`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::PoisParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// How the policy network starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Init {
    /// Random initialisation (`pois`).
    Random,
    /// Behaviour cloning first (`bc_pois`, `bc_mini_pois`).
    Bc,
}

/// Trains a POIS-family policy on `data`.
pub(crate) fn train(
    _p: &PoisParams,
    _init: Init,
    _data: &Dataset,
    _rng: &mut ChaCha20Rng,
) -> Result<Policy> {
    Err(Error::Algo {
        algo: "pois",
        msg: "not implemented yet".into(),
    })
}
