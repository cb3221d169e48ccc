use flow_engine::{Stage, StageError, TaskContext};
use rand::seq::SliceRandom;
use serde::Deserialize;

use super::artifact::SplitArtifact;
use crate::data::Dataset;

/// Random partitions of trajectory ids, from the task's own random stream: RRS split k is
/// keyed by (dataset, k, fraction, seed), so adding repeats leaves earlier splits alone.
pub(crate) struct SplitStage;

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Params {
    Rrs {
        #[allow(dead_code)]
        index: usize,
        valid_fraction: f64,
        #[allow(dead_code)]
        seed: u64,
    },
    Cv {
        folds: usize,
        #[allow(dead_code)]
        seed: u64,
    },
}

impl Stage for SplitStage {
    fn kind(&self) -> &'static str {
        super::kinds::SPLIT.0
    }
    fn version(&self) -> &'static str {
        super::kinds::SPLIT.1
    }
    fn run(&self, ctx: &TaskContext<'_>) -> Result<Vec<u8>, StageError> {
        let data: Dataset = ctx.input_json(0)?;
        let mut ids: Vec<u32> = data.trajectories.iter().map(|t| t.id).collect();
        let mut rng = ctx.rng();
        ids.shuffle(&mut rng);
        let n = ids.len();
        let out = match ctx.params::<Params>()? {
            Params::Rrs { valid_fraction, .. } => {
                let n_valid = ((n as f64 * valid_fraction).round() as usize)
                    .clamp(1, n.saturating_sub(1).max(1));
                let mut valid = ids[..n_valid].to_vec();
                let mut train = ids[n_valid..].to_vec();
                valid.sort_unstable();
                train.sort_unstable();
                SplitArtifact::Rrs { train, valid }
            }
            Params::Cv { folds, .. } => {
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
        super::to_json(&out)
    }
}
