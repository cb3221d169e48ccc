//! The checks of a pipeline on a gymnasium dataset (`dataset: {env: Hopper-v5, ...}`):
//! its data source, its algorithms (d3rlpy's), its estimator (FQE: there are no behaviour
//! probabilities for importance sampling), its truth (rollouts) and the Python worker
//! that runs its tasks, asked for its libraries before anything is computed.

use std::path::{Path, PathBuf};

use flow_engine::spec::{SourceMap, SpecError};

use super::limits;
use super::spec::{DataFormat, MixtureSpec, PipelineFile};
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
    /// Episodes of several behaviour policies, component after component
    /// (`dataset.mixture`; D4RL's `medium-expert` is a medium and an expert policy).
    Mixture {
        /// Its components, in order (at least two).
        components: Vec<GymComponent>,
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

/// One behaviour policy of a mixture and the episodes it draws.
#[derive(Debug, Clone, PartialEq)]
pub struct GymComponent {
    /// Number of episodes.
    pub episodes: usize,
    /// The policy's file and bytes (`None`: uniform random actions).
    pub policy: Option<(PathBuf, Vec<u8>)>,
}

impl GymData {
    /// The episodes generated (`None` for a file, counted when it is read).
    pub fn generated(&self) -> Option<usize> {
        match self {
            GymData::Generate { episodes, .. } => Some(*episodes),
            GymData::Mixture { components } => Some(components.iter().map(|c| c.episodes).sum()),
            GymData::Import { .. } => None,
        }
    }
}

/// Most behaviour policies of one mixture.
const MAX_COMPONENTS: usize = 64;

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
    // A mixture is checked before the probe: its mistakes need no Python to report.
    let mixed = d
        .mixture
        .as_deref()
        .map(|m| mixture(f, map, m, &resolve))
        .transpose()?;
    let python = crate::python::interpreter();
    let libs = crate::python::probe(&python).map_err(|m| err("dataset.env", m))?;
    if let Some(components) = mixed {
        let n = components.iter().map(|c| c.episodes).sum();
        return Ok((
            GymSource {
                env: env.to_string(),
                data: GymData::Mixture { components },
                max_steps,
                library: libs.key(),
                fqe,
                threads: f.threads.unwrap_or(1),
            },
            n,
        ));
    }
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

/// `dataset.mixture`: at least two components of at least one episode each, every policy
/// `random` or a file that reads, and nothing of a single-policy or imported dataset beside.
fn mixture(
    f: &PipelineFile,
    map: &SourceMap,
    m: &[MixtureSpec],
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> Result<Vec<GymComponent>, SpecError> {
    let err = |field: &str, msg: String| map.error(field, msg);
    let d = &f.dataset;
    for (field, set, why) in [
        (
            "episodes",
            d.episodes.is_some(),
            "a mixture counts its episodes per component",
        ),
        (
            "behavior",
            d.behavior.is_some(),
            "a mixture names a policy per component",
        ),
        ("file", d.file.is_some(), "a file's data are logged already"),
        ("format", d.format.is_some(), "`format` goes with `file`"),
    ] {
        if set {
            return Err(err(
                &format!("dataset.{field}"),
                format!("`{field}` does not go with `mixture`: {why}"),
            ));
        }
    }
    if m.len() < 2 {
        return Err(err(
            "dataset.mixture",
            format!(
                "a mixture needs at least 2 behaviour policies, got {}; one policy is \
                 `episodes: N` with `behavior: {{policy: FILE}}`",
                m.len()
            ),
        ));
    }
    limits::at_most("behaviour policies in a mixture", m.len(), MAX_COMPONENTS)
        .map_err(|msg| err("dataset.mixture", msg))?;
    let mut out = Vec::with_capacity(m.len());
    for (i, c) in m.iter().enumerate() {
        let at = format!("dataset.mixture[{i}]");
        if c.episodes == 0 {
            return Err(err(&format!("{at}.episodes"), "must be at least 1".into()));
        }
        limits::at_most("episodes", c.episodes, limits::MAX_TRAJECTORIES)
            .map_err(|msg| err(&format!("{at}.episodes"), msg))?;
        let policy = match c.policy.as_str() {
            "random" => None,
            "" => {
                return Err(err(
                    &format!("{at}.policy"),
                    "`random` or a policy file (docs/continuous-protocol.md)".into(),
                ));
            }
            file => {
                let p = resolve(Path::new(file));
                let bytes = std::fs::read(&p).map_err(|e| {
                    err(
                        &format!("{at}.policy"),
                        format!("cannot read {}: {e}", p.display()),
                    )
                })?;
                Some((p, bytes))
            }
        };
        out.push(GymComponent {
            episodes: c.episodes,
            policy,
        });
    }
    let total: usize = out.iter().map(|c| c.episodes).sum();
    limits::at_most("episodes", total, limits::MAX_TRAJECTORIES)
        .map_err(|msg| err("dataset.mixture", msg))?;
    Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A gymnasium pipeline whose dataset is `dataset` (indented under `dataset:`).
    fn text(dataset: &str) -> String {
        format!(
            "name: m
seed: 1
dataset:
  env: Hopper-v5
  max_steps: 20
{dataset}splits: {{rrs: {{repeats: 1}}}}
algorithms:
  - algo: d3rlpy-bcq
ope: fqe
selectors: [one-split]
"
        )
    }

    const GOOD: &str = "  mixture:
    - {policy: medium.json, episodes: 3}
    - {policy: random, episodes: 2}
    - {policy: sub/expert.json, episodes: 4}
";

    /// The pipeline written to a folder with its policy files.
    fn write(dataset: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("medium.json"), b"medium").unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        std::fs::write(dir.path().join("sub/expert.json"), b"expert").unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(&p, text(dataset)).unwrap();
        (dir, p)
    }

    /// The mixture's components, checked without the probe.
    fn components(dataset: &str) -> Result<Vec<GymComponent>, SpecError> {
        let (dir, p) = write(dataset);
        let (f, map): (PipelineFile, SourceMap) = flow_engine::spec::load_yaml(&p)?;
        let resolve = |q: &Path| dir.path().join(q);
        mixture(&f, &map, f.dataset.mixture.as_deref().unwrap(), &resolve)
    }

    #[test]
    fn a_mixture_is_its_components_in_order_with_their_files_read() {
        let c = components(GOOD).unwrap();
        assert_eq!(c.len(), 3);
        assert_eq!(
            c.iter().map(|c| c.episodes).collect::<Vec<_>>(),
            vec![3, 2, 4]
        );
        let (p, bytes) = c[0].policy.as_ref().unwrap();
        assert!(p.ends_with("medium.json"));
        assert_eq!(bytes, b"medium");
        assert!(c[1].policy.is_none());
        assert!(c[2].policy.as_ref().unwrap().0.ends_with("sub/expert.json"));
        assert_eq!(c[2].policy.as_ref().unwrap().1, b"expert");
        let data = GymData::Mixture { components: c };
        assert_eq!(data.generated(), Some(9));
    }

    /// `dataset` refused at `line`, naming `field`, with `needle` in the message, all
    /// before the worker is probed (these tests need no Python).
    fn refused(dataset: &str, line: usize, field: &str, needle: &str) {
        let (_d, p) = write(dataset);
        let e = crate::pipeline::load(&p).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (line, field), "{e}");
        assert!(e.to_string().contains(needle), "{e}");
        assert!(e.to_string().contains("p.yaml"), "{e}");
    }

    #[test]
    fn bad_mixtures_are_located_errors() {
        refused(
            "  mixture:\n    - {policy: medium.json, episodes: 3}\n",
            7,
            "dataset.mixture",
            "at least 2 behaviour policies, got 1",
        );
        refused("  mixture: []\n", 6, "dataset.mixture", "got 0");
        refused(
            "  mixture:\n    - {policy: medium.json, episodes: 3}\n    - {policy: random, episodes: 0}\n",
            8,
            "dataset.mixture[1].episodes",
            "must be at least 1",
        );
        refused(
            "  mixture:\n    - {policy: missing.json, episodes: 3}\n    - {policy: random, episodes: 2}\n",
            7,
            "dataset.mixture[0].policy",
            "cannot read",
        );
        refused(
            "  mixture:\n    - {policy: '', episodes: 3}\n    - {policy: random, episodes: 2}\n",
            7,
            "dataset.mixture[0].policy",
            "`random` or a policy file",
        );
        refused(
            "  mixture:\n    - {policy: random, episodes: 300000}\n    - {policy: random, episodes: 2}\n",
            7,
            "dataset.mixture[0].episodes",
            "above the limit",
        );
        refused(
            &format!("  episodes: 5\n{GOOD}"),
            6,
            "dataset.episodes",
            "does not go with `mixture`",
        );
        refused(
            &format!("  behavior: {{policy: medium.json}}\n{GOOD}"),
            6,
            "dataset.behavior",
            "a mixture names a policy per component",
        );
        refused(
            &format!("  file: medium.json\n{GOOD}"),
            6,
            "dataset.file",
            "does not go with `mixture`",
        );
        // Unknown and missing fields of a component: the parser's own located errors.
        refused(
            "  mixture:\n    - {policy: random, episodes: 2, epsilon: 0.1}\n    - {policy: random, episodes: 2}\n",
            7,
            "dataset.mixture[0].epsilon",
            "unknown field",
        );
        refused(
            "  mixture:\n    - {policy: random}\n    - {policy: random, episodes: 2}\n",
            7,
            "dataset.mixture[0]",
            "episodes",
        );
    }

    #[test]
    fn a_mixture_needs_a_gymnasium_env() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            "name: m\nseed: 1\ndataset:\n  env: sepsis-pomdp\n  trajectories: 20\n  mixture:\n    - {policy: random, episodes: 2}\n    - {policy: random, episodes: 2}\nsplits: {rrs: {repeats: 1}}\nalgorithms:\n  - algo: bc\nselectors: [one-split]\n",
        )
        .unwrap();
        let e = crate::pipeline::load(&p).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (7, "dataset.mixture"), "{e}");
        assert!(e.to_string().contains("gymnasium"), "{e}");
    }
}
