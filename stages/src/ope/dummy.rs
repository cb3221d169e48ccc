//! `dummy`: an estimator registered in test builds only, to prove that an estimator is
//! this file plus its line in `estimators!` (and `mod dummy;`). It estimates 1 whatever
//! the policy.

use super::config::OpeConfig;
use super::terms::Terms;
use super::weights::PolicyPass;
use crate::Result;
use crate::data::{Dataset, Policy};

/// One value of 1 per trajectory.
pub(super) fn terms(data: &Dataset, _: &Policy, _: PolicyPass, _: &OpeConfig) -> Result<Terms> {
    Ok(Terms::Mean {
        values: vec![1.0; data.trajectories.len()],
    })
}

#[cfg(test)]
mod tests {
    use crate::ope::{Estimator, OpeConfig, contributions};
    use crate::sim::chain;

    #[test]
    fn the_registry_line_gives_name_version_parsing_and_estimates() {
        let e: Estimator = "dummy".parse().unwrap();
        assert!(Estimator::ALL.contains(&e) && Estimator::NAMES.contains(&"dummy"));
        assert_eq!((e.name(), e.version()), ("dummy", "1"));
        let data = chain::generate(&chain::uniform_policy(), 10, 1).unwrap();
        let c = contributions(e, &data, &chain::optimal_policy(), &OpeConfig::default());
        assert_eq!(c.unwrap().estimate(), 1.0);
    }

    #[test]
    fn a_pipeline_validates_and_plans_the_registered_estimator() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.yaml");
        std::fs::write(
            &path,
            "name: t\nseed: 1\ndataset: {env: chain, trajectories: 40}\n\
             splits:\n  rrs: {repeats: 2}\nalgorithms:\n  - algo: horizon\n\
             ope: dummy\nselectors: [rrs-2, oracle]\n",
        )
        .unwrap();
        let e = crate::pipeline::load(&path).unwrap().expand().unwrap();
        crate::stage::registry().check_dag(&e.dag).unwrap();
        let evals: Vec<_> = e.dag.tasks().filter(|t| t.stage() == "evaluate").collect();
        assert!(!evals.is_empty());
        // `<evaluate's version>+<estimator>.<its version>`
        assert!(
            evals
                .iter()
                .all(|t| t.fingerprint.version.ends_with("+dummy.1"))
        );
    }
}
