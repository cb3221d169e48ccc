//! The calls stages make into the simulator, data-file and bootstrap modules, in one
//! place so the adapters stay independent of those modules' internal layout.

use rand_chacha::ChaCha20Rng;

use crate::data::csv::Format;
use crate::data::{Dataset, DomainKind, Policy};
use crate::error::Result;
use crate::ope::Contributions;
use crate::sim::Truth;

/// Parses a data file's bytes; `name` is the file name used in error messages.
pub fn read_csv_bytes(bytes: &[u8], format: Format, name: &str) -> Result<Dataset> {
    crate::data::csv::read_from(bytes, std::path::Path::new(name), format)
}

/// Exact true value of a policy.
pub(crate) fn exact_value(domain: DomainKind, policy: &Policy) -> Result<f64> {
    crate::sim::true_value(domain, policy, Truth::Exact, 0)
}

/// Mean return of `n` seeded rollouts.
pub(crate) fn rollout_value(
    domain: DomainKind,
    policy: &Policy,
    n: usize,
    seed: u64,
) -> Result<f64> {
    crate::sim::true_value(domain, policy, Truth::Rollouts(n), seed)
}

/// BCa lower bound of an estimate from its contributions.
pub(crate) fn bca_lower_bound(
    c: &Contributions,
    resamples: usize,
    alpha: f64,
    rng: &mut ChaCha20Rng,
) -> Result<f64> {
    let cfg = crate::ope::BcaConfig {
        resamples,
        alpha,
        ..Default::default()
    };
    crate::ope::bca_bound(c, &cfg, rng).map(|b| b.lower)
}
