use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::artifact::SplitArtifact;
use crate::data::Dataset;

/// How many best-return trajectories each half of an RRS split holds: what Theorem 1's
/// failure is about. A trajectory is best-return when its return is the dataset's highest
/// (within 1e-9 of it, relative). A split is successful when both halves hold one; a
/// method that sees only unsuccessful splits cannot learn and confirm the best policy
/// (the chain's `tau_h`). For Sepsis the best return is a discharge, found in every half.
pub(crate) struct CoverageStage;

/// No parameters. Inputs: the dataset, then the RRS split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CoverageParams {}

/// The counts of one split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Coverage {
    /// Best-return trajectories in the training half.
    pub train_best: usize,
    /// Best-return trajectories in the validation half.
    pub valid_best: usize,
}

impl Coverage {
    /// Both halves hold a best-return trajectory.
    pub fn successful(self) -> bool {
        self.train_best > 0 && self.valid_best > 0
    }
}

impl TaskKind for CoverageStage {
    const NAME: &'static str = "coverage";
    const VERSION: &'static str = "1";
    type Params = CoverageParams;
    /// The dataset and one of its RRS splits.
    type Inputs = (Dep<Dataset>, Dep<SplitArtifact>);
    type Output = Coverage;

    /// Milliseconds: a cluster run computes it in its coordinating process.
    fn local(_: &CoverageParams) -> bool {
        true
    }

    fn run(
        &self,
        _p: CoverageParams,
        (data, split): Self::Inputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Coverage, StageError> {
        let data = ctx.get_shared(&data)?;
        let split = ctx.get(&split)?;
        let SplitArtifact::Rrs { train, valid } = split else {
            return Err(StageError::msg("coverage reads an RRS split"));
        };
        Ok(coverage(&data, &train, &valid))
    }
}

fn coverage(data: &Dataset, train: &[u32], valid: &[u32]) -> Coverage {
    let returns: Vec<(u32, f64)> = data.trajectories.iter().map(|t| (t.id, t.ret())).collect();
    coverage_of(&returns, train, valid)
}

/// The counts of best-return trajectories (by `(id, return)`) in `train` and `valid`.
/// Shared with the continuous-control coverage (`gym-coverage`).
pub(crate) fn coverage_of(returns: &[(u32, f64)], train: &[u32], valid: &[u32]) -> Coverage {
    let best = returns
        .iter()
        .map(|&(_, r)| r)
        .fold(f64::NEG_INFINITY, f64::max);
    let tol = 1e-9 * best.abs().max(1.0);
    let is_best: std::collections::HashMap<u32, bool> = returns
        .iter()
        .map(|&(id, r)| (id, r >= best - tol))
        .collect();
    let count = |ids: &[u32]| ids.iter().filter(|i| is_best.get(i) == Some(&true)).count();
    Coverage {
        train_best: count(train),
        valid_best: count(valid),
    }
}

impl flow_engine::Json for Coverage {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_tau_h_on_each_side() {
        let d = crate::sim::chain::generate_with_optimal(40, 3, 2).unwrap();
        let opt: Vec<u32> = d
            .trajectories
            .iter()
            .filter(|t| crate::sim::chain::is_tau_h(t))
            .map(|t| t.id)
            .collect();
        assert_eq!(opt.len(), 3);
        let others: Vec<u32> = d
            .trajectories
            .iter()
            .map(|t| t.id)
            .filter(|i| !opt.contains(i))
            .collect();
        let mut train = vec![opt[0], opt[1]];
        train.extend(&others[..18]);
        let mut valid = vec![opt[2]];
        valid.extend(&others[18..]);
        let c = coverage(&d, &train, &valid);
        assert_eq!((c.train_best, c.valid_best), (2, 1));
        assert!(c.successful());
        let mut all_train = opt.clone();
        all_train.extend(&others[..17]);
        let c = coverage(&d, &all_train, &others[17..]);
        assert_eq!((c.train_best, c.valid_best), (3, 0));
        assert!(!c.successful());
    }
}
