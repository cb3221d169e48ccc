//! The checks of a pipeline on a gymnasium dataset (`dataset: {env: Hopper-v5, ...}`):
//! its data source, its algorithms (d3rlpy's), its estimator (FQE: there are no behaviour
//! probabilities for importance sampling), its truth (rollouts) and the Python worker
//! that runs its tasks, asked for its libraries before anything is computed.

use std::path::{Path, PathBuf};

use flow_engine::spec::{SourceMap, SpecError};

use super::limits;
use super::spec::{DataFormat, PipelineFile};
use crate::algo::{ALGORITHMS, AlgoConfig};
use crate::data::DomainKind;
use crate::data::episodes::{Episodes, GymFormat};
use crate::ope::Estimator;
use crate::sim::Truth;

/// A gymnasium dataset and what its tasks need of the Python worker.
#[derive(Debug, Clone, PartialEq)]
pub struct GymSource {
    /// The gymnasium id.
    pub env: String,
    /// Generated episodes, or a user's file.
    pub data: GymData,
    /// Steps after which an episode and a rollout are cut.
    pub max_steps: usize,
    /// The libraries' versions the worker reported (part of every key).
    pub library: String,
    /// FQE's settings.
    pub fqe: crate::stage::FqeSettings,
    /// torch's threads per task.
    pub threads: usize,
}

/// Where a gymnasium dataset comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum GymData {
    /// `episodes` episodes drawn by uniform random actions, or by a policy file.
    Generate {
        /// Number of episodes.
        episodes: usize,
        /// The behaviour policy's file and bytes (`None`: uniform random actions).
        policy: Option<(PathBuf, Vec<u8>)>,
    },
    /// A D4RL, Minari or robomimic file.
    Import {
        /// Resolved path.
        path: PathBuf,
        /// Its format.
        format: GymFormat,
        /// Its bytes.
        bytes: Vec<u8>,
    },
}

/// Rollouts of a true value when the file does not say.
pub(crate) const GYM_ROLLOUTS: usize = 10;

/// Steps after which an episode is cut when the file does not say (gymnasium's limit for
/// the MuJoCo tasks).
const DEFAULT_MAX_STEPS: usize = 1000;

/// Most steps of one episode.
const MAX_STEPS: usize = 100_000;

/// Most torch threads per task (`threads:`), as many as `--jobs` may be.
const MAX_THREADS: usize = 256;

/// The algorithms that train on gymnasium data, for messages.
fn continuous_names() -> String {
    ALGORITHMS
        .iter()
        .filter(|n| n.starts_with("d3rlpy-") || **n == "command")
        .copied()
        .collect::<Vec<_>>()
        .join(", ")
}

/// Whether `config` can train on the pipeline's data (`domain`: `None` for gymnasium).
pub(crate) fn check_algorithm_domain(
    config: &AlgoConfig,
    domain: Option<DomainKind>,
) -> Result<(), String> {
    match (domain, config.continuous()) {
        (None, false) if !config.gymnasium() => Err(format!(
            "`{}` trains on flow's own simulators and CSV data; a gymnasium dataset needs \
             a continuous-control algorithm or your own `command`: {}",
            config.name(),
            continuous_names()
        )),
        (Some(d), true) => Err(format!(
            "`{}` is a continuous-control algorithm: it needs a gymnasium dataset \
             (`env: Hopper-v5`), not {d}",
            config.name()
        )),
        _ => Ok(()),
    }
}

/// What a gymnasium pipeline sets beside its data: FQE as the estimator and its settings,
/// no tabular-only dataset field, the steps per episode.
fn gym_settings(
    f: &PipelineFile,
    map: &SourceMap,
) -> Result<(usize, crate::stage::FqeSettings), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    let d = &f.dataset;
    if f.ope != Estimator::Fqe {
        return Err(err(
            "ope",
            format!(
                "`{}` needs the behaviour policy's action probabilities, which gymnasium \
                 data do not have: use `ope: fqe`",
                f.ope
            ),
        ));
    }
    for (field, set) in [
        ("trajectories", d.trajectories.is_some()),
        ("optimal_episodes", d.optimal_episodes.is_some()),
        ("csv", d.csv.is_some()),
    ] {
        if set {
            let hint = match field {
                "trajectories" => " (a gymnasium dataset counts `episodes`)",
                "csv" => " (a gymnasium dataset reads a `file`)",
                _ => "",
            };
            return Err(err(
                &format!("dataset.{field}"),
                format!("`{field}` does not go with a gymnasium `env`{hint}"),
            ));
        }
    }
    if let Some(t) = f.threads
        && !(1..=MAX_THREADS).contains(&t)
    {
        return Err(err(
            "threads",
            format!("torch's threads per task must be in 1..={MAX_THREADS}, got {t}"),
        ));
    }
    let max_steps = d.max_steps.unwrap_or(DEFAULT_MAX_STEPS);
    if max_steps == 0 {
        return Err(err("dataset.max_steps", "must be at least 1".into()));
    }
    limits::at_most("steps per episode", max_steps, MAX_STEPS)
        .map_err(|m| err("dataset.max_steps", m))?;
    let fqe = f.fqe.clone().unwrap_or_default();
    fqe.check().map_err(|e| match e {
        crate::Error::Param { field, msg } => err(&format!("fqe.{field}"), msg),
        other => err("fqe", other.to_string()),
    })?;
    Ok((max_steps, fqe))
}

/// The `dataset:` section of a gymnasium pipeline, and its episodes when they are known
/// now (a file is converted here, so a malformed file stops the run before anything is
/// computed). The worker is probed first: without it nothing can run.
pub(crate) fn gym_source(
    path: &Path,
    f: &PipelineFile,
    map: &SourceMap,
    env: &str,
) -> Result<(GymSource, usize), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    let d = &f.dataset;
    let (max_steps, fqe) = gym_settings(f, map)?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let resolve = |p: &Path| -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            dir.join(p)
        }
    };
    let read = |field: &str, p: &Path| {
        std::fs::read(p).map_err(|e| err(field, format!("cannot read {}: {e}", p.display())))
    };
    let python = crate::python::interpreter();
    let libs = crate::python::probe(&python).map_err(|m| err("dataset.env", m))?;
    let (data, n) = match (&d.file, d.episodes) {
        (Some(_), Some(_)) => {
            return Err(err(
                "dataset.episodes",
                "give either `episodes` (generated) or `file` (imported), not both".into(),
            ));
        }
        (None, None) => {
            return Err(err(
                "dataset",
                "a gymnasium dataset needs `episodes` (generated) or `file` (a D4RL, Minari \
                 or robomimic file)"
                    .into(),
            ));
        }
        (None, Some(n)) => {
            if n < 2 {
                return Err(err("dataset.episodes", "needs at least 2 episodes".into()));
            }
            limits::at_most("episodes", n, limits::MAX_TRAJECTORIES)
                .map_err(|m| err("dataset.episodes", m))?;
            if d.format.is_some() {
                return Err(err(
                    "dataset.format",
                    "`format` goes with `file`, not with generated `episodes`".into(),
                ));
            }
            let policy = match &d.behavior {
                None => None,
                Some(b) if b.policy == "random" && b.epsilon.is_none() => None,
                Some(b) if b.epsilon.is_some() => {
                    return Err(err(
                        "dataset.behavior.epsilon",
                        "a gymnasium behaviour policy has no `epsilon`".into(),
                    ));
                }
                Some(b) => {
                    let p = resolve(Path::new(&b.policy));
                    let bytes = read("dataset.behavior.policy", &p)?;
                    Some((p, bytes))
                }
            };
            (
                GymData::Generate {
                    episodes: n,
                    policy,
                },
                n,
            )
        }
        (Some(file), None) => {
            let format = match d.format {
                Some(DataFormat::Gym(g)) => g,
                Some(DataFormat::Csv(c)) => {
                    return Err(err(
                        "dataset.format",
                        format!(
                            "`{c}` is a CSV layout; a gymnasium `file` is d4rl, minari or robomimic"
                        ),
                    ));
                }
                None => {
                    return Err(err(
                        "dataset.format",
                        "a gymnasium `file` needs `format: d4rl | minari | robomimic`".into(),
                    ));
                }
            };
            if d.behavior.is_some() {
                return Err(err(
                    "dataset.behavior",
                    "`behavior` goes with generated `episodes`; a file's data are logged already"
                        .into(),
                ));
            }
            let path = resolve(file);
            let bytes = read("dataset.file", &path)?;
            let episodes = import_now(&path, format, env).map_err(|m| err("dataset.file", m))?;
            (
                GymData::Import {
                    path,
                    format,
                    bytes,
                },
                episodes.len(),
            )
        }
    };
    Ok((
        GymSource {
            env: env.to_string(),
            data,
            max_steps,
            library: libs.key(),
            fqe,
            threads: f.threads.unwrap_or(1),
        },
        n,
    ))
}

/// Converts a user's file now, to report a malformed one before anything runs.
fn import_now(path: &Path, format: GymFormat, env: &str) -> Result<Episodes, String> {
    let dir = crate::python::scratch("import").map_err(|e| format!("a scratch folder: {e}"))?;
    let out = dir.join("episodes.bin");
    let abs = std::path::absolute(path).map_err(|e| e.to_string())?;
    let request = serde_json::json!({
        "file": abs,
        "format": format.to_string(),
        "env": env,
        "out": out,
    });
    let result = crate::python::run_verb(
        "import",
        &request,
        &dir,
        std::time::Duration::from_secs(3600),
        &|| false,
    )
    .map_err(|e| e.to_string())
    .and_then(|()| {
        let bytes = std::fs::read(&out).map_err(|e| e.to_string())?;
        Episodes::parse(&bytes).map_err(|e| e.to_string())
    });
    let _ = std::fs::remove_dir_all(&dir);
    result
}

/// The truth of a gymnasium pipeline: rollouts (or none), never an exact model. (Its
/// estimator, FQE, is checked with its dataset, before the worker is probed.)
pub(crate) fn check_gym_truth(map: &SourceMap, truth: Truth) -> Result<(), SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    if truth == Truth::Exact {
        return Err(err(
            "truth",
            "a gymnasium environment has no exact model: use `truth: {rollouts: N}`".into(),
        ));
    }
    if let Truth::Rollouts(0) = truth {
        return Err(err("truth", "needs at least 1 rollout".into()));
    }
    Ok(())
}
