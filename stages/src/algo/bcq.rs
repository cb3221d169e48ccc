//! `bcq`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::BcqParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `bcq` on `data`.
pub(crate) fn train(_p: &BcqParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "bcq",
        msg: "not implemented yet".into(),
    })
}
