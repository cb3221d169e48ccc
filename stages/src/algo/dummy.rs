//! `dummy`: an algorithm registered in test builds only, to prove that an algorithm is
//! this file plus its line in `algorithms!` (and `mod dummy;`). It plays the uniform
//! policy; `level` only exists to have a default, a range check and an id.

use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};

use super::hyperparams::{self as hp, Hyperparams};
use crate::data::{Dataset, Policy};
use crate::error::{Error, Result};
use crate::nn::Mlp;

/// The dummy's one parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DummyParams {
    /// Any level in 1..=3; no effect.
    #[serde(default = "DummyParams::level_default")]
    pub level: usize,
}

impl DummyParams {
    fn level_default() -> usize {
        1
    }
}

impl Hyperparams for DummyParams {
    const TABULAR_ONLY: bool = true;
    fn check(&self) -> Result<()> {
        hp::pos("level", (1..=3).contains(&self.level), "must be in 1..=3")
    }
}

/// The uniform policy over `data`'s observations.
pub(crate) fn train(
    _: &DummyParams,
    data: &Dataset,
    _: Option<Mlp>,
    _: &mut ChaCha20Rng,
) -> Result<Policy> {
    let n_obs = data.n_obs().ok_or_else(|| Error::Algo {
        algo: "dummy",
        msg: "needs a tabular domain".into(),
    })?;
    Ok(Policy::uniform_table(n_obs, data.n_actions()))
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use crate::algo::{ALGORITHMS, AlgoConfig, train};
    use crate::sim::chain;

    fn params(json: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
        json.as_object().unwrap().clone()
    }

    #[test]
    fn the_registry_line_gives_name_version_defaults_checks_and_training() {
        assert!(ALGORITHMS.contains(&"dummy"));
        let cfg = AlgoConfig::from_params("dummy", &Default::default()).unwrap();
        assert_eq!(
            (cfg.name(), cfg.version(), cfg.id()),
            ("dummy", "1", "dummy".into())
        );
        assert!(cfg.tabular_only() && cfg.pretraining(0).is_none());
        assert_eq!(cfg.canonical_params(), serde_json::json!({"level": 1}));
        let two = AlgoConfig::from_params("dummy", &params(serde_json::json!({"level": 2})));
        assert_eq!(two.unwrap().id(), "dummy{level=2}");
        let e = AlgoConfig::from_params("dummy", &params(serde_json::json!({"level": 9})));
        assert!(e.unwrap_err().to_string().contains("level"));
        let e = AlgoConfig::from_params("dummy", &params(serde_json::json!({"levl": 1})));
        assert!(e.unwrap_err().to_string().contains("levl"));

        let data = chain::generate(&chain::uniform_policy(), 20, 3).unwrap();
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(0);
        let pi = train(&cfg, &data, &mut rng).unwrap();
        assert_eq!(pi, crate::data::Policy::uniform_table(6, 2));
    }

    #[test]
    fn a_pipeline_validates_and_plans_the_registered_algorithm() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.yaml");
        std::fs::write(
            &path,
            "name: t\nseed: 1\ndataset: {env: chain, trajectories: 40}\n\
             splits:\n  rrs: {repeats: 2}\nalgorithms:\n  - algo: dummy\n    grid: {level: [1, 3]}\n\
             ope: wis\nselectors: [rrs-2, oracle]\n",
        )
        .unwrap();
        let p = crate::pipeline::load(&path).unwrap();
        let ids: Vec<&str> = p.ahs.iter().map(|a| a.id.as_str()).collect();
        assert_eq!(ids, ["dummy", "dummy{level=3}"]);
        let e = p.expand().unwrap();
        crate::stage::registry().check_dag(&e.dag).unwrap();
        let trains: Vec<_> = e.dag.tasks().filter(|t| t.stage() == "train").collect();
        assert!(!trains.is_empty());
        assert!(trains.iter().all(|t| t.fingerprint.version == "1+dummy.1"
            && t.ah.as_deref().unwrap().starts_with("dummy")));

        std::fs::write(
            &path,
            "name: t\nseed: 1\ndataset: {env: chain, trajectories: 40}\n\
             splits:\n  rrs: {repeats: 2}\nalgorithms:\n  - algo: dumy\nope: wis\nselectors: [oracle]\n",
        )
        .unwrap();
        let e = crate::pipeline::load(&path).unwrap_err().to_string();
        assert!(e.contains("dummy"), "the list of names holds it: {e}");
    }
}
