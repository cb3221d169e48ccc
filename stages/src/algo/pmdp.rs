//! `pmdp`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::PmdpParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `pmdp` on `data`.
pub(crate) fn train(_p: &PmdpParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "pmdp",
        msg: "not implemented yet".into(),
    })
}
