use std::borrow::Cow;

use flow_engine::{Dep, StageError, TaskContext, TaskKind};
use serde::{Deserialize, Serialize};

use super::PolicyFile;
use crate::stage::artifact::TrueValue;

/// The true value of a continuous-control policy: its mean undiscounted return over
/// `episodes` rollouts in the environment. The rollouts' seeds come from the parameters
/// (`seed`, the same for every policy of a pipeline), not from the policy's key, so every
/// policy meets the same start states and comparisons between them share their noise.
pub(crate) struct GymTruthStage;

/// The environment and the rollouts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymTruthParams {
    /// The gymnasium id.
    pub env: String,
    /// Number of rollouts.
    pub episodes: usize,
    /// Steps after which a rollout is cut.
    pub max_steps: usize,
    /// Episode `i` resets with `seed + i`.
    pub seed: u32,
    /// The libraries' versions.
    pub library: String,
}

/// What the worker's `rollout` writes.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Returns {
    returns: Vec<f64>,
    lengths: Vec<usize>,
}

impl TaskKind for GymTruthStage {
    const NAME: &'static str = "gym-truth";
    const VERSION: &'static str = "1";
    type Params = GymTruthParams;
    /// The policy.
    type Inputs = Dep<PolicyFile>;
    type Output = TrueValue;

    fn version(_: &GymTruthParams) -> Cow<'static, str> {
        super::versioned(Self::VERSION)
    }

    fn run(
        &self,
        p: GymTruthParams,
        policy: Dep<PolicyFile>,
        ctx: &TaskContext<'_>,
    ) -> Result<TrueValue, StageError> {
        let policy = super::put(ctx, "policy.d3", ctx.bytes(&policy)?)?;
        let out = super::out_path(ctx, "returns.json")?;
        let request = serde_json::json!({
            "policy": policy,
            "env": p.env,
            "episodes": p.episodes,
            "max_steps": p.max_steps,
            "seed": p.seed,
            "out": out,
        });
        super::run(ctx, "rollout", &request)?;
        let r: Returns = serde_json::from_slice(&super::get("the returns", &out)?)
            .map_err(|e| StageError::wrap("the worker's returns file", e))?;
        if r.returns.len() != p.episodes || r.lengths.len() != p.episodes {
            return Err(StageError::msg(format!(
                "the worker returned {} returns and {} lengths, {} rollouts were asked for",
                r.returns.len(),
                r.lengths.len(),
                p.episodes
            )));
        }
        if let Some(l) = r.lengths.iter().find(|&&l| l == 0 || l > p.max_steps) {
            return Err(StageError::msg(format!(
                "the worker returned a rollout of {l} steps; they last 1 to {}",
                p.max_steps
            )));
        }
        Ok(TrueValue(Some(
            r.returns.iter().sum::<f64>() / r.returns.len() as f64,
        )))
    }
}
