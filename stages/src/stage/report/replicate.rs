//! One replicate's artifacts and the figure procedure's draws on them: what every result
//! file is built from.

use crate::select::{DrawSummary, MethodDraws};
use crate::stage::artifact::{RetrainResult, ScoresArtifact};

use super::params::ReportParams;

/// One replicate's inputs and the figure procedure's draws on it.
pub(super) struct Replicate {
    pub scores: ScoresArtifact,
    pub retrains: Vec<RetrainResult>,
    /// Per selector (pipeline order), when the table has true values.
    pub methods: Vec<Option<MethodDraws>>,
    pub oracle: Option<f64>,
}

/// Every replicate, in order, with the seed of its draws.
pub(super) type Reps = [([u8; 32], Replicate)];

/// Per selector: each replicate's summary of its draws (`None` without true values).
pub(super) type Summaries = [Vec<Option<DrawSummary>>];

/// The random stream `name` of the replicate seeded by `key`: ChaCha20 seeded by
/// `blake3(key, name)`.
pub(super) fn stream(key: &[u8; 32], name: &str) -> rand_chacha::ChaCha20Rng {
    let mut h = blake3::Hasher::new();
    h.update(key);
    h.update(name.as_bytes());
    <rand_chacha::ChaCha20Rng as rand::SeedableRng>::from_seed(*h.finalize().as_bytes())
}

/// Per selector: each replicate's summary of its draws (`None` without true values).
pub(super) fn summaries(p: &ReportParams, reps: &Reps) -> Vec<Vec<Option<DrawSummary>>> {
    (0..p.selectors.len())
        .map(|i| {
            reps.iter()
                .map(|(_, rep)| {
                    let m = rep.methods[i].as_ref()?;
                    Some(m.summary(rep.oracle?))
                })
                .collect()
        })
        .collect()
}
