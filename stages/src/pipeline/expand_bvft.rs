//! The BVFT selectors' tasks: per AH pair, its FQE fits on the first RRS split
//! (`bvft-fqe`: the policy trained on `train_0`, fitted on `valid_0`), and one `bvft`
//! tournament per strategy the listed selectors read, which the score table then reads.

use flow_engine::{Dag, Dep, TaskKind};

use crate::data::{Dataset, Policy};
use crate::ope::RESOLUTIONS;
use crate::select::{BvftStrategy, Selector};
use crate::stage::bvft::{BvftArtifact, BvftParams, BvftStage};
use crate::stage::bvft_fqe::{BvftFqeParams, BvftFqeStage};

/// The strategies `selectors` read, in order, without repeats.
pub(super) fn strategies(selectors: &[Selector]) -> Vec<BvftStrategy> {
    let mut out: Vec<BvftStrategy> = Vec::new();
    for s in selectors.iter().filter_map(|s| s.needs().bvft) {
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// The tournaments of `strategies` over `split0`, each pair's (id, label, policy trained
/// on `train_0`), all fitted and compared on `valid` (`valid_0`, labelled `valid_label`).
pub(super) fn tasks(
    dag: &mut Dag,
    prefix: &str,
    strategies: &[BvftStrategy],
    split0: &[(String, String, Dep<Policy>)],
    valid: Dep<Dataset>,
    valid_label: &str,
) -> flow_engine::Result<Vec<Dep<BvftArtifact>>> {
    if strategies.is_empty() {
        return Ok(Vec::new());
    }
    let fqe = BvftFqeStage::template(&BvftFqeParams {
        variants: crate::ope::bvft_fqe_variants(),
    })?;
    let mut fits = Vec::with_capacity(split0.len());
    for (_, label, policy) in split0 {
        let t = fqe
            .task(
                &(*policy, valid),
                format!("bvft-fqe {label} on {valid_label}"),
            )
            .with_ah(label);
        fits.push(dag.add_task(t)?);
    }
    let ahs: Vec<String> = split0.iter().map(|(id, _, _)| id.clone()).collect();
    strategies
        .iter()
        .map(|&strategy| {
            let p = BvftParams {
                strategy,
                resolutions: RESOLUTIONS.to_vec(),
                ahs: ahs.clone(),
            };
            let label = format!("{prefix}bvft {strategy} on {valid_label}");
            dag.add_task(BvftStage::task(&p, &(valid, fits.clone()), label)?)
        })
        .collect()
}
