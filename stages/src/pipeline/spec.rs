use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;

use crate::data::DomainKind;
use crate::data::csv::Format;
use crate::data::episodes::GymFormat;
use crate::ope::Estimator;
use crate::select::Selector;
use crate::sim::Truth;
use crate::stage::BcaParams;

use super::executor::ExecutorSpec;

/// A pipeline file as written. Checked by [`super::load`]; see the README for the schema.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineFile {
    /// Results go to `results/<name>/`.
    pub name: String,
    /// Root seed of data generation and splits.
    #[serde(default)]
    pub seed: u64,
    /// Where the data come from.
    pub dataset: DatasetSpec,
    /// Partitions to build.
    pub splits: SplitsSpec,
    /// Algorithms with grids and fixed parameters.
    pub algorithms: Vec<AlgoEntry>,
    /// OPE estimator used for every score.
    #[serde(default = "default_ope")]
    pub ope: Estimator,
    /// Selection procedures to run.
    pub selectors: Vec<Selector>,
    /// How true values are computed.
    #[serde(default)]
    pub truth: Option<Truth>,
    /// BCa bootstrap settings.
    #[serde(default)]
    pub bca: BcaParams,
    /// All-data retrainings of every AH pair.
    #[serde(default)]
    pub retrain: RetrainSpec,
    /// Independent repetitions of the whole experiment: newly simulated datasets, or
    /// reseeded splittings of a CSV dataset.
    #[serde(default = "one")]
    pub replicates: usize,
    /// The figure procedure.
    #[serde(default)]
    pub figure: FigureSpec,
    /// Where the tasks run; never part of a key.
    #[serde(default)]
    pub executor: ExecutorSpec,
    /// FQE's settings on a gymnasium dataset (`ope: fqe`).
    #[serde(default)]
    pub fqe: Option<crate::stage::FqeSettings>,
    /// torch's threads per d3rlpy training and FQE fit on a gymnasium dataset (1 unless
    /// set); part of their keys, and counted in `--jobs`.
    #[serde(default)]
    pub threads: Option<usize>,
}

fn one() -> usize {
    1
}

/// `retrain: {seeds: 3}`: each AH pair is trained this many times on all data (seed =
/// retrain index in the key); the deployed value is their mean.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetrainSpec {
    /// Number of all-data trainings per AH pair.
    #[serde(default = "one")]
    pub seeds: usize,
}

impl Default for RetrainSpec {
    fn default() -> Self {
        RetrainSpec { seeds: 1 }
    }
}

/// `figure: {draws: 500}`: draws of each method's splits in the figure procedure.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureSpec {
    /// Draws per method and replicate (the paper's heat maps use 500).
    #[serde(default = "default_draws")]
    pub draws: usize,
}

fn default_draws() -> usize {
    500
}

impl Default for FigureSpec {
    fn default() -> Self {
        FigureSpec {
            draws: default_draws(),
        }
    }
}

fn default_ope() -> Estimator {
    Estimator::Wis
}

/// `dataset:`: a simulator (`env`, `trajectories`, `behavior`), a file (`csv`, `format`),
/// or a gymnasium environment (`env: Hopper-v5`, `episodes`, `max_steps`, `behavior`; or
/// `mixture` of several behaviour policies; or `file`, `format: d4rl | minari | robomimic`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSpec {
    /// Simulator name, or a gymnasium id.
    pub env: Option<EnvName>,
    /// Gymnasium: episodes to generate.
    pub episodes: Option<usize>,
    /// Gymnasium: steps after which an episode (and a rollout) is cut.
    pub max_steps: Option<usize>,
    /// Gymnasium: a D4RL, Minari or robomimic file, relative to the pipeline file.
    pub file: Option<PathBuf>,
    /// Number of trajectories to simulate.
    pub trajectories: Option<usize>,
    /// Behaviour policy of the simulated data.
    pub behavior: Option<BehaviorSpec>,
    /// Gymnasium: episodes of several behaviour policies in one dataset, in this order
    /// (D4RL's `medium-expert`), instead of `episodes` and `behavior`.
    pub mixture: Option<Vec<MixtureSpec>>,
    /// Chain only: exactly this many optimal episodes (Theorem 1's dataset).
    pub optimal_episodes: Option<usize>,
    /// A logged-data file, relative to the pipeline file.
    pub csv: Option<PathBuf>,
    /// The file's format (`csv`: ssr-sepsis, ...; `file`: d4rl, minari, robomimic).
    pub format: Option<DataFormat>,
}

/// `dataset.format`: a CSV layout or a continuous-control file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataFormat {
    /// One of the authors' CSV layouts (with `csv`).
    Csv(Format),
    /// D4RL, Minari or robomimic (with `file`).
    Gym(GymFormat),
}

impl<'de> Deserialize<'de> for DataFormat {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<DataFormat, D::Error> {
        let s = String::deserialize(d)?;
        if let Some(f) = Format::from_name(&s) {
            return Ok(DataFormat::Csv(f));
        }
        if let Some(f) = GymFormat::from_name(&s) {
            return Ok(DataFormat::Gym(f));
        }
        Err(serde::de::Error::custom(format!(
            "unknown format `{s}`, expected one of {} (with `csv`) or {} (with `file`)",
            Format::NAMES.join(", "),
            GymFormat::NAMES.join(", ")
        )))
    }
}

/// `dataset.env`: one of flow's simulators, or a gymnasium id (`Name-vN`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EnvName {
    /// A simulator of flow's own.
    Domain(DomainKind),
    /// A gymnasium environment with continuous observations and actions.
    Gym(String),
}

impl<'de> Deserialize<'de> for EnvName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<EnvName, D::Error> {
        let s = String::deserialize(d)?;
        if let Some(k) = DomainKind::from_name(&s) {
            return Ok(EnvName::Domain(k));
        }
        if is_gym_id(&s) {
            return Ok(EnvName::Gym(s));
        }
        Err(serde::de::Error::custom(format!(
            "unknown env `{s}`, expected one of {} or a gymnasium id such as Hopper-v5",
            DomainKind::NAMES.join(", ")
        )))
    }
}

/// A gymnasium id: `[namespace/]Name-vN`, ASCII letters, digits, `_` and `-` in the name.
fn is_gym_id(s: &str) -> bool {
    let name = s.rsplit('/').next().unwrap_or(s);
    let Some((base, version)) = name.rsplit_once("-v") else {
        return false;
    };
    !base.is_empty()
        && base.starts_with(|c: char| c.is_ascii_alphabetic())
        && base
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        && !version.is_empty()
        && version.chars().all(|c| c.is_ascii_digit())
        && s.len() <= 100
}

/// `behavior: {policy: behavior, epsilon: 0.05}`. The policy is named as in
/// `flow env value --policy` (`behavior` or `uniform`); the old spelling `optimal` for the
/// paper's behaviour policy is accepted with a deprecation warning.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviorSpec {
    /// `behavior` (epsilon-noised optimal, marginalised for the POMDP) or `uniform`.
    #[serde(default = "default_behavior")]
    pub policy: String,
    /// Noise mixed into the optimal policy (`behavior` only; 0.05 when left out).
    #[serde(default)]
    pub epsilon: Option<f64>,
}

fn default_behavior() -> String {
    "behavior".into()
}
/// The behaviour policy's noise when the file leaves it out. A uniform policy has none,
/// but its dataset task has always been keyed with this value, so it keeps it.
pub(crate) const DEFAULT_EPSILON: f64 = 0.05;

impl Default for BehaviorSpec {
    fn default() -> Self {
        BehaviorSpec {
            policy: default_behavior(),
            epsilon: None,
        }
    }
}

/// One component of `dataset.mixture`: `{policy: behavior/hopper-expert.json, episodes: 250}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixtureSpec {
    /// `random` (uniform actions) or a policy file, relative to the pipeline file.
    pub policy: String,
    /// Episodes this policy contributes.
    pub episodes: usize,
}

/// `splits:`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitsSpec {
    /// Repeated random subsampling.
    pub rrs: Option<RrsSpec>,
    /// M-fold partitions to build.
    #[serde(default)]
    pub cv: Vec<usize>,
}

/// `rrs: {repeats: 5, valid_fraction: 0.5}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RrsSpec {
    /// Number of random splits K.
    pub repeats: usize,
    /// Fraction of trajectories in each validation half.
    #[serde(default = "default_valid_fraction")]
    pub valid_fraction: f64,
    /// What the figure procedure draws `one-split`, `bca` and `rrs-K` from: `halves`
    /// (every split and its swap, the paper's procedure; swaps are then always built) or
    /// `splits`.
    #[serde(default)]
    pub pool: crate::select::SplitPool,
}

fn default_valid_fraction() -> f64 {
    0.5
}

/// One `algorithms:` entry: an algorithm, a grid (cross product) and fixed parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgoEntry {
    /// Algorithm name.
    pub algo: String,
    /// Hyperparameter -> list of values.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<serde_json::Value>>,
    /// Hyperparameter -> value, shared by every grid point.
    #[serde(default)]
    pub params: BTreeMap<String, serde_json::Value>,
}
