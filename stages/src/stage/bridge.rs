//! The calls stages make into the simulator, data-file and bootstrap modules, in one
//! place so the adapters stay independent of those modules' internal layout.

use rand_chacha::ChaCha20Rng;

use crate::data::csv::Format;
use crate::data::{Dataset, DomainKind, Policy};
use crate::error::{Error, Result};
use crate::ope::Contributions;
use crate::sim::{NamedPolicy, Truth};

/// Simulates `n` trajectories of `domain` under the pipeline's behaviour policy:
/// `optimal` is the paper's behaviour (the optimal policy with `epsilon` noise,
/// marginalised to observations for Sepsis), `uniform` is uniform random.
pub(crate) fn sample(
    domain: DomainKind,
    policy: &str,
    epsilon: f64,
    n: usize,
    seed: u64,
) -> Result<Dataset> {
    let named = match policy {
        "optimal" => NamedPolicy::Behavior,
        "uniform" => NamedPolicy::Uniform,
        other => {
            return Err(Error::Param {
                field: "behavior.policy".into(),
                msg: format!("unknown policy `{other}`"),
            });
        }
    };
    crate::sim::sample(domain, named, epsilon, n, seed)
}

/// Parses a data file's bytes; `name` is the file name used in error messages.
pub fn read_csv_bytes(bytes: &[u8], format: &str, name: &str) -> Result<Dataset> {
    let f = Format::from_name(format).ok_or_else(|| Error::Param {
        field: "format".into(),
        msg: format!("unknown format `{format}`"),
    })?;
    crate::data::csv::read_from(bytes, std::path::Path::new(name), f)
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
