use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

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
    pub ope: String,
    /// Selection procedures to run.
    pub selectors: Vec<String>,
    /// How true values are computed.
    #[serde(default)]
    pub truth: Option<Truth>,
    /// BCa bootstrap settings.
    #[serde(default)]
    pub bca: BcaSpec,
}

fn default_ope() -> String {
    "wis".into()
}

/// `dataset:`: a simulator (`env`, `trajectories`, `behavior`) or a file (`csv`, `format`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetSpec {
    /// Simulator name.
    pub env: Option<String>,
    /// Number of trajectories to simulate.
    pub trajectories: Option<usize>,
    /// Behaviour policy of the simulated data.
    pub behavior: Option<BehaviorSpec>,
    /// A logged-data file, relative to the pipeline file.
    pub csv: Option<PathBuf>,
    /// The file's format.
    pub format: Option<String>,
}

/// `behavior: {policy: optimal, epsilon: 0.05}`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviorSpec {
    /// `optimal` (epsilon-noised optimal, marginalised for the POMDP) or `uniform`.
    #[serde(default = "default_behavior")]
    pub policy: String,
    /// Noise mixed into the optimal policy.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
}

fn default_behavior() -> String {
    "optimal".into()
}
fn default_epsilon() -> f64 {
    0.05
}

impl Default for BehaviorSpec {
    fn default() -> Self {
        BehaviorSpec {
            policy: default_behavior(),
            epsilon: default_epsilon(),
        }
    }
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

/// `bca: {resamples: 100, alpha: 0.05}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BcaSpec {
    /// Bootstrap resamples B.
    #[serde(default = "default_resamples")]
    pub resamples: usize,
    /// One-sided level of the lower bound.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
}

fn default_resamples() -> usize {
    100
}
fn default_alpha() -> f64 {
    0.05
}

impl Default for BcaSpec {
    fn default() -> Self {
        BcaSpec {
            resamples: default_resamples(),
            alpha: default_alpha(),
        }
    }
}

/// `truth: exact | none | {rollouts: N}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Truth {
    /// Exact dynamic programming on the simulator's model.
    Exact,
    /// Mean return of N simulated episodes.
    Rollouts(usize),
    /// No true values (logged data of unknown origin).
    None,
}

/// Written by hand: YAML's externally tagged enums use `!tags`, but users write a map,
/// and an untagged enum would only say "did not match any variant".
impl<'de> Deserialize<'de> for Truth {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Truth;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("`exact`, `none` or `{rollouts: N}`")
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<Truth, E> {
                match s {
                    "exact" => Ok(Truth::Exact),
                    "none" => Ok(Truth::None),
                    other => Err(E::custom(format!(
                        "unknown truth `{other}`, expected `exact`, `none` or `{{rollouts: N}}`"
                    ))),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Truth, A::Error> {
                let mut n = None;
                while let Some(k) = m.next_key::<String>()? {
                    if k != "rollouts" {
                        return Err(serde::de::Error::unknown_field(&k, &["rollouts"]));
                    }
                    n = Some(m.next_value::<usize>()?);
                }
                match n {
                    Some(0) => Err(serde::de::Error::custom("rollouts must be positive")),
                    Some(n) => Ok(Truth::Rollouts(n)),
                    None => Err(serde::de::Error::missing_field("rollouts")),
                }
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::Truth;

    #[test]
    fn truth_reads_yaml_and_round_trips_json() {
        for (yaml, t) in [
            ("exact", Truth::Exact),
            ("none", Truth::None),
            ("{rollouts: 7}", Truth::Rollouts(7)),
        ] {
            let v: Truth = serde_norway::from_str(yaml).unwrap();
            assert_eq!(v, t);
            let j = serde_json::to_string(&t).unwrap();
            assert_eq!(serde_json::from_str::<Truth>(&j).unwrap(), t);
        }
        assert!(serde_norway::from_str::<Truth>("{rollouts: 0}").is_err());
    }
}
