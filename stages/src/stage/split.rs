use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::artifact::SplitArtifact;
use crate::data::Dataset;

/// Random partitions of trajectory ids, from the task's own random stream: RRS split k is
/// keyed by (dataset, k, fraction, seed), so adding repeats leaves earlier splits alone.
pub(crate) struct SplitStage;

/// Which partition. `index` and `seed` only make keys distinct; the randomness is the
/// task's stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum SplitParams {
    /// RRS split number `index`.
    Rrs {
        /// 0-based repeat.
        index: usize,
        /// Fraction of trajectories in the validation half.
        valid_fraction: f64,
        /// Root seed.
        seed: u64,
        /// Replicate (0 is left out of the key): with a CSV dataset, replicates are
        /// reseeded splittings of the same data.
        #[serde(default, skip_serializing_if = "is_zero")]
        replicate: u32,
    },
    /// An M-fold partition.
    Cv {
        /// M.
        folds: usize,
        /// Root seed.
        seed: u64,
        /// Replicate, as for RRS.
        #[serde(default, skip_serializing_if = "is_zero")]
        replicate: u32,
    },
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl TaskKind for SplitStage {
    const NAME: &'static str = "split";
    const VERSION: &'static str = "1";
    type Params = SplitParams;
    type Inputs = Dep<Dataset>;
    type Output = SplitArtifact;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &SplitParams) -> bool {
        true
    }

    fn run(
        &self,
        p: SplitParams,
        data: Dep<Dataset>,
        ctx: &TaskContext<'_>,
    ) -> Result<SplitArtifact, StageError> {
        let data = ctx.get_shared(&data)?;
        let ids: Vec<u32> = data.trajectories.iter().map(|t| t.id).collect();
        split_ids(ids, &p, &mut ctx.rng())
    }
}

/// Splits trajectory `ids` as `p` says: shuffled by `rng`, then cut (RRS) or dealt out
/// (CV); each side sorted. Shared with the continuous-control split (`gym-split`).
pub(crate) fn split_ids(
    mut ids: Vec<u32>,
    p: &SplitParams,
    rng: &mut rand_chacha::ChaCha20Rng,
) -> Result<SplitArtifact, StageError> {
    ids.shuffle(rng);
    let n = ids.len();
    let out = match *p {
        SplitParams::Rrs { valid_fraction, .. } => {
            let n_valid =
                ((n as f64 * valid_fraction).round() as usize).clamp(1, n.saturating_sub(1).max(1));
            let mut valid = ids[..n_valid].to_vec();
            let mut train = ids[n_valid..].to_vec();
            valid.sort_unstable();
            train.sort_unstable();
            SplitArtifact::Rrs { train, valid }
        }
        SplitParams::Cv { folds, .. } => {
            if folds > n {
                return Err(StageError::msg(format!(
                    "{folds}-fold CV needs at least {folds} trajectories, have {n}"
                )));
            }
            let mut f: Vec<Vec<u32>> = vec![Vec::new(); folds];
            for (i, id) in ids.into_iter().enumerate() {
                f[i % folds].push(id);
            }
            for x in &mut f {
                x.sort_unstable();
            }
            SplitArtifact::Cv { folds: f }
        }
    };
    Ok(out)
}
