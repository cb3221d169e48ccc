//! `bc`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::BcParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `bc` on `data`.
pub(crate) fn train(_p: &BcParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "bc",
        msg: "not implemented yet".into(),
    })
}
