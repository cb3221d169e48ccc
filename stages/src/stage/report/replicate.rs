//! One replicate's artifacts and the figure procedure's draws on them: what every result
//! file is built from.

use crate::select::{DrawSummary, MethodDraws, Selector, SplitPool, draws};
use crate::stage::artifact::{RetrainResult, ScoresArtifact};

/// One replicate's inputs and the figure procedure's draws on it.
pub(super) struct Replicate {
    pub scores: ScoresArtifact,
    pub retrains: Vec<RetrainResult>,
    /// Per selector (pipeline order), when the table has true values.
    pub methods: Vec<Option<MethodDraws>>,
    pub oracle: Option<f64>,
}

/// Every replicate, in order, with the seed of its draws.
pub(super) type Reps = [([u8; 32], Replicate)];

/// The figure procedure's draws of each selector, in the order given (`None` without true
/// values, or when the method cannot run on the table). Each selector draws from its own
/// stream, named by the selector, so its draws do not depend on which other selectors are
/// listed or in which order.
pub(super) fn method_draws(
    scores: &ScoresArtifact,
    selectors: &[Selector],
    pool: SplitPool,
    n_draws: usize,
    seed: &[u8; 32],
) -> Vec<Option<MethodDraws>> {
    let oracle = scores.table.oracle_value();
    let coverage = (!scores.coverage.is_empty()).then_some(scores.coverage.as_slice());
    selectors
        .iter()
        .map(|&s| {
            oracle?;
            draws(
                &scores.table,
                s,
                pool,
                coverage,
                n_draws,
                &mut stream(seed, &s.to_string()),
            )
            .ok()
        })
        .collect()
}

/// Per selector: each replicate's summary of its draws (`None` without true values).
pub(super) type Summaries = [Vec<Option<DrawSummary>>];

/// The random stream `name` of the replicate seeded by `key`: ChaCha20 seeded by
/// `blake3(key, name)`.
pub(super) fn stream(key: &[u8; 32], name: &str) -> rand_chacha::ChaCha20Rng {
    let mut h = blake3::Hasher::new();
    h.update(key);
    h.update(name.as_bytes());
    <rand_chacha::ChaCha20Rng as rand::SeedableRng>::from_seed(*h.finalize().as_bytes())
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use proptest::prelude::*;

    use super::*;
    use crate::ope::Estimator;
    use crate::select::{AhScores, ScoreTable};

    /// Every selector the table below can feed (3 splits with swaps, 5 folds).
    const SELECTORS: [&str; 9] = [
        "one-split",
        "bca",
        "cv-2",
        "cv-5",
        "rrs-2",
        "rrs-3",
        "nested-cv-2",
        "nested-cv-3",
        "oracle",
    ];

    fn artifact(values: &[f64], true_values: &[f64]) -> ScoresArtifact {
        let mut at = values.iter().copied().cycle();
        let mut take = |n: usize| -> Vec<f64> { (0..n).map(|_| at.next().unwrap()).collect() };
        let rows = true_values
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let mut r = AhScores::new(format!("p{i}"));
                r.splits = take(3);
                r.swaps = take(3);
                r.folds.insert(2, take(2));
                r.folds.insert(5, take(5));
                r.bca_splits = take(3);
                r.bca_swaps = take(3);
                r.true_value = Some(t);
                r.true_values = vec![t];
                r
            })
            .collect();
        ScoresArtifact {
            estimator: Estimator::Wis,
            table: ScoreTable { rows },
            rows: Vec::new(),
            configs: BTreeMap::new(),
            coverage: vec![true, false, true],
            pool_seed: Some([7; 32]),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The figure procedure's draws of a selector are the same whichever selectors are
        /// listed beside it and in whatever order (issue 22): a method's numbers never move
        /// when another method is added to the pipeline.
        #[test]
        fn draws_do_not_depend_on_the_selector_list(
            // Scores on a coarse grid, so ties (drawn from the same stream) occur.
            values in prop::collection::vec((0u8..6).prop_map(f64::from), 24..60),
            true_values in prop::collection::vec((0u8..4).prop_map(f64::from), 2..6),
            listed in prop::sample::subsequence(SELECTORS.to_vec(), 1..=SELECTORS.len())
                .prop_shuffle(),
            pool in prop_oneof![Just(SplitPool::Halves), Just(SplitPool::Splits)],
            seed in any::<[u8; 32]>(),
        ) {
            let scores = artifact(&values, &true_values);
            let selectors: Vec<Selector> = listed.iter().map(|s| s.parse().unwrap()).collect();
            let together = method_draws(&scores, &selectors, pool, 40, &seed);
            prop_assert_eq!(together.len(), selectors.len());
            for (s, drawn) in selectors.iter().zip(&together) {
                let alone = method_draws(&scores, &[*s], pool, 40, &seed);
                prop_assert!(drawn.is_some(), "`{}` drew nothing", s);
                prop_assert_eq!(drawn, &alone[0], "`{}`", s);
            }
        }
    }
}
