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

/// The file a dataset reads: the user's file to import, or the behaviour policy.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct GymDataInputs {
    /// The file's bytes.
    pub file: Option<Dep<Bytes>>,
}

impl Inputs<GymDataParams> for GymDataInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        out.extend(self.file.map(|d| d.key()));
    }
    fn read(p: &GymDataParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        let has_file = !matches!(
            p,
            GymDataParams::Generate {
                behavior: GymBehavior::Random,
                ..
            }
        );
        Ok(GymDataInputs {
            file: r.dep_if(has_file)?,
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
        let file = match inputs.file {
            Some(f) => Some(super::put(ctx, "input.bin", ctx.bytes(&f)?)?),
            None => None,
        };
        let request = match &p {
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
            GymDataParams::Generate { .. } => "generate",
            GymDataParams::Import { .. } => "import",
        };
        super::run(ctx, verb, &request)?;
        let bytes = super::get("the episodes", &out)?;
        Episodes::parse(&bytes).map_err(|e| StageError::msg(format!("the worker's {verb}: {e}")))
    }
}
