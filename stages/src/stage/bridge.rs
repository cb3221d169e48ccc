//! The calls stages make into the simulator, data-file and bootstrap modules, in one
//! place so the adapters stay independent of those modules' internal layout.

use rand_chacha::ChaCha20Rng;

use crate::data::{Dataset, DomainKind, Policy};
use crate::error::{Error, Result};
use crate::ope::Contributions;

fn missing(what: &str) -> Error {
    Error::Data(format!("{what} is not available in this build yet"))
}

/// Simulates `n` trajectories of `domain` under the named behaviour policy.
pub(crate) fn sample(
    _domain: DomainKind,
    _policy: &str,
    _epsilon: f64,
    _n: usize,
    _seed: u64,
) -> Result<Dataset> {
    Err(missing("simulation"))
}

/// Parses a data file's bytes.
pub fn read_csv_bytes(_bytes: &[u8], _format: &str, _name: &str) -> Result<Dataset> {
    Err(missing("CSV import"))
}

/// Exact true value of a policy.
pub(crate) fn exact_value(_domain: DomainKind, _policy: &Policy) -> Result<f64> {
    Err(missing("exact value"))
}

/// Mean return of `n` seeded rollouts.
pub(crate) fn rollout_value(
    _domain: DomainKind,
    _policy: &Policy,
    _n: usize,
    _seed: u64,
) -> Result<f64> {
    Err(missing("rollouts"))
}

/// BCa lower bound of an estimate from its contributions.
pub(crate) fn bca_lower_bound(
    _c: &Contributions,
    _resamples: usize,
    _alpha: f64,
    _rng: &mut ChaCha20Rng,
) -> Result<f64> {
    Err(missing("BCa"))
}
