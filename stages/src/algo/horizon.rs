//! `horizon`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::HorizonParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `horizon` on `data`.
pub(crate) fn train(_p: &HorizonParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "horizon",
        msg: "not implemented yet".into(),
    })
}
