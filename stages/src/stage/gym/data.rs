use std::borrow::Cow;

use flow_engine::{Bytes, Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use serde::{Deserialize, Serialize};

use crate::data::Episodes;
use crate::data::episodes::GymFormat;

/// A continuous-control dataset: episodes of a gymnasium environment drawn by a behaviour
/// policy (`generate`), or a D4RL, Minari or robomimic file converted (`import`), both
/// by the Python worker into the protocol's episodes file.
pub(crate) struct GymDataStage;

/// Where the data come from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum GymDataParams {
    /// Seeded episodes of `env`. Inputs: the behaviour policy's file, unless `random`.
    Generate {
        /// The gymnasium id.
        env: String,
        /// `random` (uniform actions) or `policy` (the file input).
        behavior: GymBehavior,
        /// Number of episodes.
        episodes: usize,
        /// Steps after which an episode is cut.
        max_steps: usize,
        /// The pipeline's seed.
        seed: u64,
        /// Replicate index (0 left out of the key).
        #[serde(default, skip_serializing_if = "is_zero")]
        replicate: u32,
        /// The libraries' versions.
        library: String,
    },
    /// Seeded episodes of `env` drawn by several behaviour policies, component after
    /// component (D4RL's `medium-expert`). Inputs: the policy file of each component that
    /// is not `random`, in order.
    Mixture {
        /// The gymnasium id.
        env: String,
        /// The components, in order.
        components: Vec<GymComponentParams>,
        /// Steps after which an episode is cut.
        max_steps: usize,
        /// The pipeline's seed.
        seed: u64,
        /// Replicate index (0 left out of the key).
        #[serde(default, skip_serializing_if = "is_zero")]
        replicate: u32,
        /// The libraries' versions.
        library: String,
    },
    /// A user's file, converted. Inputs: the file.
    Import {
        /// `d4rl`, `minari` or `robomimic`.
        format: GymFormat,
        /// The gymnasium id the data belong to.
        env: String,
        /// The libraries' versions.
        library: String,
    },
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

/// The behaviour policy of generated data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum GymBehavior {
    /// Uniform actions from the action space.
    Random,
    /// A policy file (the task's input).
    Policy,
}

/// One behaviour policy of a mixture: how it acts and how many episodes it draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct GymComponentParams {
    /// `random` (uniform actions) or `policy` (the next file input).
    pub behavior: GymBehavior,
    /// Number of episodes.
    pub episodes: usize,
}

/// The files a dataset reads: the user's file to import, or the behaviour policies (one,
/// or one per component of a mixture that is not `random`), in order.
#[derive(Debug, Clone, Default)]
pub(crate) struct GymDataInputs {
    /// The files' bytes.
    pub files: Vec<Dep<Bytes>>,
}

impl GymDataParams {
    /// How many files the task reads.
    fn files(&self) -> usize {
        match self {
            GymDataParams::Generate { behavior, .. } => {
                usize::from(*behavior == GymBehavior::Policy)
            }
            GymDataParams::Mixture { components, .. } => components
                .iter()
                .filter(|c| c.behavior == GymBehavior::Policy)
                .count(),
            GymDataParams::Import { .. } => 1,
        }
    }
}

impl Inputs<GymDataParams> for GymDataInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.extend(self.files.iter().map(|d| d.key()));
    }
    fn read(p: &GymDataParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        Ok(GymDataInputs {
            files: r.deps(p.files())?,
        })
    }
}

impl TaskKind for GymDataStage {
    const NAME: &'static str = "gym-data";
    const VERSION: &'static str = "1";
    type Params = GymDataParams;
    type Inputs = GymDataInputs;
    type Output = Episodes;

    fn version(_: &GymDataParams) -> Cow<'static, str> {
        super::versioned(Self::VERSION)
    }

    fn run(
        &self,
        p: GymDataParams,
        inputs: GymDataInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<Episodes, StageError> {
        let out = super::out_path(ctx, "episodes.bin")?;
        let mut files = Vec::with_capacity(inputs.files.len());
        for (i, f) in inputs.files.iter().enumerate() {
            // The one file of a generated or imported dataset keeps its old name.
            let name = match i {
                0 => "input.bin".to_string(),
                i => format!("input-{i}.bin"),
            };
            files.push(super::put(ctx, &name, ctx.bytes(f)?)?);
        }
        let file = files.first().cloned();
        let request = match &p {
            GymDataParams::Mixture {
                env,
                components,
                max_steps,
                ..
            } => return mixture(ctx, env, components, *max_steps, &files),
            GymDataParams::Generate {
                env,
                behavior,
                episodes,
                max_steps,
                ..
            } => serde_json::json!({
                "env": env,
                "policy": match behavior {
                    GymBehavior::Random => serde_json::json!("random"),
                    GymBehavior::Policy => serde_json::json!({"file": file}),
                },
                "episodes": episodes,
                "max_steps": max_steps,
                "seed": super::seed32(ctx),
                "out": out,
            }),
            GymDataParams::Import { format, env, .. } => serde_json::json!({
                "file": file,
                "format": format.to_string(),
                "env": env,
                "out": out,
            }),
        };
        let verb = match p {
            GymDataParams::Generate { .. } | GymDataParams::Mixture { .. } => "generate",
            GymDataParams::Import { .. } => "import",
        };
        super::run(ctx, verb, &request)?;
        let bytes = super::get("the episodes", &out)?;
        Episodes::parse(&bytes).map_err(|e| StageError::msg(format!("the worker's {verb}: {e}")))
    }
}

/// A mixture's episodes: one `generate` of the worker per component, component k with the
/// task's seed plus the episodes before it (so that episode j of the dataset resets with
/// seed + j, as in a dataset of one policy, and each component's random actions have a
/// stream of their own), concatenated in order. `files`: the policy files, in order.
fn mixture(
    ctx: &TaskContext<'_>,
    env: &str,
    components: &[GymComponentParams],
    max_steps: usize,
    files: &[std::path::PathBuf],
) -> Result<Episodes, StageError> {
    let seed = super::seed32(ctx);
    let mut files = files.iter();
    let mut first = 0u32;
    let mut parts = Vec::with_capacity(components.len());
    for (k, c) in components.iter().enumerate() {
        let out = super::out_path(ctx, &format!("episodes-{k}.bin"))?;
        let policy = match c.behavior {
            GymBehavior::Random => serde_json::json!("random"),
            GymBehavior::Policy => {
                let file = files
                    .next()
                    .ok_or_else(|| StageError::msg(format!("component {k} has no policy file")))?;
                serde_json::json!({ "file": file })
            }
        };
        let request = serde_json::json!({
            "env": env,
            "policy": policy,
            "episodes": c.episodes,
            "max_steps": max_steps,
            "seed": seed.wrapping_add(first),
            "out": out,
        });
        super::run(ctx, "generate", &request)?;
        let bytes = super::get("the episodes", &out)?;
        let part = Episodes::parse(&bytes)
            .map_err(|e| StageError::msg(format!("the worker's generate of component {k}: {e}")))?;
        let returns = part.returns();
        tracing::info!(
            component = k,
            episodes = c.episodes,
            mean_return = returns.iter().sum::<f64>() / returns.len().max(1) as f64,
            "mixture component generated"
        );
        parts.push(part);
        // At most MAX_TRAJECTORIES episodes in all: no wrap in practice.
        first = first.wrapping_add(c.episodes as u32);
    }
    Episodes::concat(parts).map_err(|e| StageError::msg(format!("the mixture: {e}")))
}
