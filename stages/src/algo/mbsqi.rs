//! `mbsqi`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::MbsqiParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `mbsqi` on `data`.
pub(crate) fn train(_p: &MbsqiParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "mbsqi",
        msg: "not implemented yet".into(),
    })
}
