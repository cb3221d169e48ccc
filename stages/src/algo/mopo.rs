//! `mopo`: not implemented yet.

use rand_chacha::ChaCha20Rng;

use super::params::MopoParams;
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};

/// Trains `mopo` on `data`.
pub(crate) fn train(_p: &MopoParams, _data: &Dataset, _rng: &mut ChaCha20Rng) -> Result<Policy> {
    Err(Error::Algo {
        algo: "mopo",
        msg: "not implemented yet".into(),
    })
}
