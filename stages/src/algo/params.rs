//! Hyperparameters of every algorithm, with the paper's defaults, so `- algo: bcq` alone
//! is a complete AH pair. YAML names are the field names.

use serde::{Deserialize, Serialize};

use super::AlgoConfig;
use crate::error::{Error, Result};

fn hidden_64() -> Vec<usize> {
    vec![64, 64]
}
fn lr_default() -> f64 {
    1e-3
}
fn batch_64() -> usize {
    64
}

/// Behaviour cloning (paper grid: hidden [32,32]/[64,64]/[128,128], epochs 15/20/25,
/// safety 0/0.01/0.05).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcParams::epochs_default")]
    pub epochs: usize,
    /// Actions whose behaviour probability is below this are masked out.
    #[serde(default = "BcParams::safety_default")]
    pub safety: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
}
impl BcParams {
    fn epochs_default() -> usize {
        20
    }
    fn safety_default() -> f64 {
        0.01
    }
}

/// Discrete BCQ (paper grid: hidden 32/64/128, epochs 15/20/25, threshold 0.1/0.3/0.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcqParams {
    /// Hidden layer widths of the Q and imitation networks.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcqParams::epochs_default")]
    pub epochs: usize,
    /// BCQ threshold: actions with relative behaviour probability below it are not maxed over.
    #[serde(default = "BcqParams::threshold_default")]
    pub threshold: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
}
impl BcqParams {
    fn epochs_default() -> usize {
        20
    }
    fn threshold_default() -> f64 {
        0.3
    }
}

/// MBS-QI: BCQ plus state clipping (paper grid: BCQ's x beta 1/2/4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MbsqiParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcqParams::epochs_default")]
    pub epochs: usize,
    /// BCQ threshold.
    #[serde(default = "BcqParams::threshold_default")]
    pub threshold: f64,
    /// State-clipping threshold on the estimated density.
    #[serde(default = "MbsqiParams::beta_default")]
    pub beta: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
}
impl MbsqiParams {
    fn beta_default() -> f64 {
        2.0
    }
}

/// POIS and its BC-initialised variants (paper grid: hidden x epochs x safety x
/// ess_penalty 0/0.01/0.05). `batch` counts trajectories; 0 means the whole train set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoisParams {
    /// Hidden layer widths.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Passes over the data.
    #[serde(default = "BcParams::epochs_default")]
    pub epochs: usize,
    /// Behaviour probabilities below this are zeroed and the rest renormalised.
    #[serde(default = "BcParams::safety_default")]
    pub safety: f64,
    /// Weight of the 1/ESS penalty.
    #[serde(default = "PoisParams::ess_default")]
    pub ess_penalty: f64,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Trajectories per gradient step; 0 = all (POIS, BC+POIS), 4 for BC+mini-POIS.
    #[serde(default)]
    pub batch: usize,
}
impl PoisParams {
    fn ess_default() -> f64 {
        0.01
    }
}

/// Pessimistic ensemble of tabular MLE MDPs (paper grid: iterations 1000/5000/10000,
/// beta 0/0.1/0.5, ensembles 3/5/7, temperature 0.05/0.1/0.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PmdpParams {
    /// Training iterations of the ensemble: each draws 64 logged transitions per model,
    /// with replacement, into that model's counts (the authors' `trainDynamics`).
    #[serde(default = "PmdpParams::iterations_default")]
    pub iterations: usize,
    /// Hoeffding penalty coefficient `beta` of `beta sqrt(2 ln(1/delta) / N(s,a))`.
    #[serde(default = "PmdpParams::beta_default")]
    pub beta: f64,
    /// Number of MDP models; value iteration draws one of them per sweep.
    #[serde(default = "PmdpParams::ensembles_default")]
    pub ensembles: usize,
    /// Softmax temperature of the final policy.
    #[serde(default = "PmdpParams::temperature_default")]
    pub temperature: f64,
}
impl PmdpParams {
    fn iterations_default() -> usize {
        5000
    }
    fn beta_default() -> f64 {
        0.1
    }
    fn ensembles_default() -> usize {
        5
    }
    fn temperature_default() -> f64 {
        0.1
    }
}

/// MOPO (paper grid: hidden [32,32]/[64,64]/[128,128], iterations 1000/2000/3000,
/// lambda 0/0.1/0.2, ensembles 3/4/5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MopoParams {
    /// Hidden layer widths of the policy and dynamics networks.
    #[serde(default = "hidden_64")]
    pub hidden: Vec<usize>,
    /// Policy-optimisation iterations.
    #[serde(default = "MopoParams::iterations_default")]
    pub iterations: usize,
    /// Uncertainty penalty.
    #[serde(default = "MopoParams::lambda_default")]
    pub lambda: f64,
    /// Dynamics models in the ensemble.
    #[serde(default = "MopoParams::ensembles_default")]
    pub ensembles: usize,
    /// Adam learning rate.
    #[serde(default = "lr_default")]
    pub lr: f64,
    /// Minibatch size in transitions.
    #[serde(default = "batch_64")]
    pub batch: usize,
}
impl MopoParams {
    fn iterations_default() -> usize {
        2000
    }
    fn lambda_default() -> f64 {
        0.1
    }
    fn ensembles_default() -> usize {
        4
    }
}

/// The chain MDP's horizon-h MLE planner A_h of Theorem 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonParams {
    /// Planning horizon, 1..=6.
    #[serde(default = "HorizonParams::h_default")]
    pub h: usize,
}
impl HorizonParams {
    fn h_default() -> usize {
        6
    }
}

/// A user's own training program; the protocol is in [`crate::algo::command`]. `command`
/// is a template: `{train}`, `{policy}` and `{seed}` are filled by flow, `{script}` by the
/// `script` path, every other `{name}` by the parameter `name` of this AH pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandParams {
    /// The command line template, run by `sh -c` in the task's work directory.
    pub command: String,
    /// The program, relative to the pipeline file's folder. It is a dependency like every
    /// `deps` entry (its bytes enter the key) and `{script}` gives its path.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub script: Option<String>,
    /// Further files or folders the command reads, relative to the pipeline file's folder.
    /// Each appears at the same relative path inside the work directory.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub deps: Vec<String>,
    /// Seconds the command may run before its process group is killed. The default is
    /// left out of the canonical form, so pairs that do not set it keep a short id.
    #[serde(
        default = "CommandParams::timeout_default",
        skip_serializing_if = "CommandParams::is_default_timeout"
    )]
    pub timeout: f64,
    /// The remaining parameters, substituted into the template by name.
    #[serde(flatten)]
    pub vars: std::collections::BTreeMap<String, serde_json::Value>,
}

impl CommandParams {
    /// `timeout` when the pair does not set one: one hour.
    pub const TIMEOUT_DEFAULT: f64 = 3600.0;
    /// The largest `timeout` accepted: one week. A longer run is better split or given
    /// its own tool than left to a pipeline nobody watches.
    pub const TIMEOUT_MAX: f64 = 7.0 * 24.0 * 3600.0;

    /// A pair running `command` with no script, no dependencies, no parameters and the
    /// default timeout.
    pub fn new(command: impl Into<String>) -> CommandParams {
        CommandParams {
            command: command.into(),
            script: None,
            deps: Vec::new(),
            timeout: Self::TIMEOUT_DEFAULT,
            vars: Default::default(),
        }
    }

    fn timeout_default() -> f64 {
        Self::TIMEOUT_DEFAULT
    }

    fn is_default_timeout(t: &f64) -> bool {
        *t == Self::TIMEOUT_DEFAULT
    }
}

impl AlgoConfig {
    /// Builds a complete configuration from an algorithm name and its (partial) parameter
    /// object, filling defaults. An integer `hidden: n` means two layers of width n, as the
    /// paper's BCQ grid writes it. Errors name the offending field.
    pub fn from_params(
        algo: &str,
        params: &serde_json::Map<String, serde_json::Value>,
    ) -> Result<AlgoConfig> {
        let mut params = params.clone();
        for v in params.values_mut() {
            fold_negative_zero(v);
        }
        if let Some(serde_json::Value::Number(n)) = params.get("hidden") {
            let n = n.clone();
            params.insert("hidden".into(), serde_json::json!([n, n]));
        }
        if algo == "bc_mini_pois" && !params.contains_key("batch") {
            params.insert("batch".into(), serde_json::json!(4));
        }
        let cfg = AlgoConfig::decode(algo, serde_json::Value::Object(params))?;
        cfg.check()?;
        Ok(cfg)
    }

    /// The readable id of an AH pair: the algorithm and its non-default parameters, sorted
    /// by name, e.g. `bc{epochs=15,hidden=[32,32]}`. Equal configurations get equal ids.
    /// A `command` pair adds a hash of its command line.
    pub fn id(&self) -> String {
        fn compact(v: &serde_json::Value) -> String {
            match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            }
        }
        let params = self.canonical_params();
        let defaults = AlgoConfig::from_params(self.name(), &Default::default())
            .ok()
            .map(|d| d.canonical_params());
        let mut parts = Vec::new();
        if let Some(obj) = params.as_object() {
            for (k, v) in obj {
                if k == "command" {
                    continue;
                }
                let default = defaults.as_ref().and_then(|d| d.get(k));
                if default != Some(v) {
                    parts.push(format!("{k}={}", compact(v)));
                }
            }
        }
        let mut id = if parts.is_empty() {
            self.name().to_string()
        } else {
            format!("{}{{{}}}", self.name(), parts.join(","))
        };
        if let AlgoConfig::Command(c) = self {
            id.push('@');
            id.push_str(&blake3::hash(c.command.as_bytes()).to_hex()[..6]);
        }
        id
    }

    /// The canonical parameter object (every field, defaults filled), as hashed into keys.
    pub fn canonical_params(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        if let Some(o) = v.as_object_mut() {
            o.remove("algo");
        }
        v
    }
}

/// `-0.0` becomes `0.0`: keys already treat them alike, and AH ids must too, or one pair
/// would be ranked twice under two names.
fn fold_negative_zero(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Number(n) if n.as_f64() == Some(0.0) && n.is_f64() => {
            *v = serde_json::json!(0.0);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(fold_negative_zero),
        serde_json::Value::Object(o) => o.values_mut().for_each(fold_negative_zero),
        _ => {}
    }
}

/// Passes over the data of the neural algorithms.
pub const MAX_EPOCHS: usize = 10_000;
/// Iterations of P-MDP and MOPO.
pub const MAX_ITERATIONS: usize = 1_000_000;
/// Models in an ensemble.
pub const MAX_ENSEMBLES: usize = 100;
/// Hidden layers of a network.
pub const MAX_LAYERS: usize = 8;
/// Minibatch size.
pub const MAX_BATCH: usize = 1_000_000;

/// Range checks of one algorithm's hyperparameters, run when a pipeline is loaded.
pub trait Hyperparams {
    /// Whether the algorithm needs discrete observations (a tabular domain).
    const TABULAR_ONLY: bool = false;
    /// `Err(Error::Param)` naming the field that is out of range.
    fn check(&self) -> Result<()>;
}

fn epochs(n: usize) -> Result<()> {
    pos(
        "epochs",
        n > 0 && n <= MAX_EPOCHS,
        &format!("must be in 1..={MAX_EPOCHS}"),
    )
}
fn iterations(n: usize) -> Result<()> {
    pos(
        "iterations",
        n > 0 && n <= MAX_ITERATIONS,
        &format!("must be in 1..={MAX_ITERATIONS}"),
    )
}
fn ensembles(n: usize) -> Result<()> {
    pos(
        "ensembles",
        n > 0 && n <= MAX_ENSEMBLES,
        &format!("must be in 1..={MAX_ENSEMBLES}"),
    )
}
fn batch(n: usize, zero_ok: bool) -> Result<()> {
    pos(
        "batch",
        (zero_ok || n > 0) && n <= MAX_BATCH,
        &format!("must be in {}..={MAX_BATCH}", if zero_ok { 0 } else { 1 }),
    )
}

fn pos(field: &str, ok: bool, msg: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::Param {
            field: field.into(),
            msg: msg.into(),
        })
    }
}
fn hidden(h: &[usize]) -> Result<()> {
    pos(
        "hidden",
        !h.is_empty() && h.len() <= MAX_LAYERS && h.iter().all(|&w| w > 0 && w <= 4096),
        &format!("needs 1 to {MAX_LAYERS} widths in 1..=4096"),
    )
}
fn prob(field: &str, x: f64) -> Result<()> {
    pos(field, (0.0..1.0).contains(&x), "must be in [0, 1)")
}

impl Hyperparams for BcParams {
    fn check(&self) -> Result<()> {
        let p = self;
        hidden(&p.hidden)?;
        epochs(p.epochs)?;
        prob("safety", p.safety)?;
        pos("lr", p.lr > 0.0, "must be positive")?;
        batch(p.batch, false)
    }
}

impl Hyperparams for BcqParams {
    fn check(&self) -> Result<()> {
        let p = self;
        hidden(&p.hidden)?;
        epochs(p.epochs)?;
        prob("threshold", p.threshold)?;
        pos("lr", p.lr > 0.0, "must be positive")?;
        batch(p.batch, false)
    }
}

impl Hyperparams for MbsqiParams {
    fn check(&self) -> Result<()> {
        let p = self;
        hidden(&p.hidden)?;
        epochs(p.epochs)?;
        prob("threshold", p.threshold)?;
        pos("beta", p.beta >= 0.0, "must be non-negative")?;
        pos("lr", p.lr > 0.0, "must be positive")?;
        batch(p.batch, false)
    }
}

impl Hyperparams for PoisParams {
    fn check(&self) -> Result<()> {
        let p = self;
        hidden(&p.hidden)?;
        epochs(p.epochs)?;
        prob("safety", p.safety)?;
        pos("ess_penalty", p.ess_penalty >= 0.0, "must be non-negative")?;
        pos("lr", p.lr > 0.0, "must be positive")?;
        batch(p.batch, true)
    }
}

impl Hyperparams for PmdpParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        let p = self;
        iterations(p.iterations)?;
        pos("beta", p.beta >= 0.0, "must be non-negative")?;
        ensembles(p.ensembles)?;
        pos("temperature", p.temperature > 0.0, "must be positive")
    }
}

impl Hyperparams for MopoParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        let p = self;
        hidden(&p.hidden)?;
        iterations(p.iterations)?;
        pos("lambda", p.lambda >= 0.0, "must be non-negative")?;
        ensembles(p.ensembles)?;
        pos("lr", p.lr > 0.0, "must be positive")?;
        batch(p.batch, false)
    }
}

impl Hyperparams for HorizonParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        pos("h", (1..=6).contains(&self.h), "must be in 1..=6")
    }
}

impl Hyperparams for CommandParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        super::command::check(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::ALGORITHMS;

    #[test]
    fn bare_algorithm_is_complete_and_canonical() {
        let a = AlgoConfig::from_params("bcq", &Default::default()).unwrap();
        let mut m = serde_json::Map::new();
        m.insert("epochs".into(), serde_json::json!(20));
        let b = AlgoConfig::from_params("bcq", &m).unwrap();
        assert_eq!(a.canonical_params(), b.canonical_params());
        for name in ALGORITHMS.iter().filter(|n| **n != "command") {
            AlgoConfig::from_params(name, &Default::default()).unwrap();
        }
    }

    #[test]
    fn unknown_field_and_range_are_errors() {
        let mut m = serde_json::Map::new();
        m.insert("epoch".into(), serde_json::json!(20));
        let e = AlgoConfig::from_params("bc", &m).unwrap_err().to_string();
        assert!(e.contains("epoch"), "{e}");
        let mut m = serde_json::Map::new();
        m.insert("safety".into(), serde_json::json!(2.0));
        assert!(AlgoConfig::from_params("bc", &m).is_err());
    }

    #[test]
    fn integer_hidden_means_two_layers() {
        let mut m = serde_json::Map::new();
        m.insert("hidden".into(), serde_json::json!(32));
        let AlgoConfig::Bcq(p) = AlgoConfig::from_params("bcq", &m).unwrap() else {
            panic!()
        };
        assert_eq!(p.hidden, vec![32, 32]);
    }
}
