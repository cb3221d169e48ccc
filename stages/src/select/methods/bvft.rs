//! The BVFT-FQE selectors of the paper's Table *alldomains* (Zhang and Jiang 2021, as the
//! paper's appendix "Batch Value Function Tournament" describes them). Both read a score
//! that the `bvft` task computed on the first RRS split (policies trained on `train_0`,
//! FQE fitted and the tournament run on `valid_0`; `ope/bvft.rs`):
//!
//! - `bvft-pi-x-fqe`: strategy 1, "pi x FQE": the Q-functions of flow's FQE of every
//!   pair's policy in one tournament; the pair whose Q-function has the least BVFT loss.
//! - `bvft-pi-plus-fqe`: strategy 2, "pi + FQE": per pair, its FQE settings in a
//!   tournament; the pair whose winning FQE estimates the highest value.
//!
//! Neither draws splits in the figure procedure: its one choice, on split 0, is its
//! figure value (as `cv-M`'s).

use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, BvftStrategy, Evaluation, SplitSet};

fn needs(s: BvftStrategy) -> Needs {
    Needs {
        bvft: Some(s),
        ..Needs::default()
    }
}

fn score(s: BvftStrategy, row: &AhScores) -> f64 {
    row.get(Evaluation::Bvft(s)).unwrap_or(f64::NAN)
}

/// `bvft-pi-x-fqe`: minus the BVFT loss of the pair's FQE Q-function among all pairs'.
pub(crate) struct BvftPiXFqe;

impl Method for BvftPiXFqe {
    fn stem(&self) -> &'static str {
        "bvft-pi-x-fqe"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        needs(BvftStrategy::PiXFqe)
    }
    fn score(&self, _: usize, row: &AhScores, _: &SplitSet) -> f64 {
        score(BvftStrategy::PiXFqe, row)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("BVFT-FQE $\\pi$ x FQE")]
    }
}

/// `bvft-pi-plus-fqe`: the estimate of the pair's FQE setting with the least BVFT loss.
pub(crate) struct BvftPiPlusFqe;

impl Method for BvftPiPlusFqe {
    fn stem(&self) -> &'static str {
        "bvft-pi-plus-fqe"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        needs(BvftStrategy::PiPlusFqe)
    }
    fn score(&self, _: usize, row: &AhScores, _: &SplitSet) -> f64 {
        score(BvftStrategy::PiPlusFqe, row)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("BVFT-FQE $\\pi$ + FQE")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{AhScores, BvftStrategy, Evaluation, ScoreTable, Selector};

    #[test]
    fn the_bvft_selectors_read_their_scores_on_split_0() {
        for (name, s) in [
            ("bvft-pi-x-fqe", BvftStrategy::PiXFqe),
            ("bvft-pi-plus-fqe", BvftStrategy::PiPlusFqe),
        ] {
            let sel: Selector = name.parse().unwrap();
            assert_eq!(sel.to_string(), name);
            assert_eq!(sel.required(), [Evaluation::Bvft(s)]);
            // They need split 0 built, but draw no splits.
            assert_eq!((sel.rrs_needed(), sel.rrs_splits_used()), (1, None));
            assert!(!sel.needs_truth() && !sel.needs_bca() && !sel.needs_swaps());
        }
        let row = |id: &str, x: f64, p: f64| AhScores {
            bvft_pi_x_fqe: Some(x),
            bvft_pi_plus_fqe: Some(p),
            ..AhScores::new(id)
        };
        let t = ScoreTable {
            rows: vec![
                row("a", -0.3, 0.1),
                row("b", -0.1, -0.2),
                row("c", f64::NAN, 0.0),
            ],
        };
        let mut rng: rand_chacha::ChaCha20Rng = rand::SeedableRng::seed_from_u64(0);
        let pick = |s: &str, rng: &mut rand_chacha::ChaCha20Rng| {
            s.parse::<Selector>().unwrap().select(&t, rng).unwrap().ah.0
        };
        assert_eq!(pick("bvft-pi-x-fqe", &mut rng), "b");
        assert_eq!(pick("bvft-pi-plus-fqe", &mut rng), "a");
        // A table without the scores is rejected by name.
        let bare = ScoreTable {
            rows: vec![AhScores::new("a")],
        };
        let err = "bvft-pi-x-fqe"
            .parse::<Selector>()
            .unwrap()
            .select(&bare, &mut rng)
            .unwrap_err()
            .to_string();
        assert!(err.contains("bvft pi-x-fqe score"), "{err}");
    }

    fn run(dataset: &str, algorithms: &str) -> crate::stage::ReportFiles {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            format!(
                "name: bvft\nseed: 3\ndataset: {dataset}\nsplits:\n  rrs: {{repeats: 2}}\n\
                 algorithms:\n{algorithms}ope: wis\n\
                 selectors: [one-split, bvft-pi-x-fqe, bvft-pi-plus-fqe, oracle]\n\
                 figure: {{draws: 10}}\n"
            ),
        )
        .unwrap();
        let e = crate::pipeline::load(&p).unwrap().expand().unwrap();
        let labels: Vec<&str> = e.dag.tasks().map(|t| t.label.as_str()).collect();
        for l in [
            "bvft pi-x-fqe on rrs-1/valid",
            "bvft pi-plus-fqe on rrs-1/valid",
        ] {
            assert!(labels.contains(&l), "{labels:?}");
        }
        let runner = crate::testutil::run_expanded(&e, dir.path(), 1);
        crate::testutil::report_files(&runner, &e)
    }

    /// Both selectors run through the pipeline on a tabular domain (tabular FQE) and on
    /// TutorBot (linear FQE): planned on split 0, scored, selected, retrained, reported.
    #[test]
    fn the_bvft_selectors_run_on_sepsis_and_tutorbot() {
        for (dataset, algorithms) in [
            (
                "{env: sepsis-pomdp, trajectories: 40}",
                "  - algo: pmdp\n    grid: {beta: [0, 0.5], temperature: [0.05, 1.0]}\n",
            ),
            (
                "{env: tutorbot, trajectories: 30, behavior: {policy: uniform}}\ntruth: {rollouts: 20}",
                "  - algo: bc\n    grid: {epochs: [1, 3]}\n    params: {hidden: [8]}\n",
            ),
        ] {
            let files = run(dataset, algorithms);
            let methods = &files.files["methods.csv"];
            let order: Vec<&str> = methods
                .lines()
                .skip(1)
                .map(|l| l.split(',').next().unwrap())
                .collect();
            assert_eq!(
                order,
                ["one-split", "bvft-pi-x-fqe", "bvft-pi-plus-fqe", "oracle"],
                "{methods}"
            );
            let summary = &files.files["summary.md"];
            for s in ["bvft-pi-x-fqe", "bvft-pi-plus-fqe"] {
                assert!(summary.contains(&format!("| {s} | `")), "{summary}");
                assert!(files.files["selection.json"].contains(&format!("\"{s}\"")));
            }
        }
    }

    /// Without a BVFT selector the score table's parameters have no `bvft` field, so its
    /// key (and every key after it) is what it was before these selectors existed.
    #[test]
    fn without_bvft_the_score_table_is_unchanged() {
        let (p, _) = crate::stage::scores::ScoresParams::new(
            Vec::new(),
            Vec::new(),
            crate::ope::Estimator::Wis,
            Default::default(),
        );
        let json = serde_json::to_string(&p).unwrap();
        assert!(!json.contains("bvft"), "{json}");
        let row = serde_json::to_string(&AhScores::new("a")).unwrap();
        assert!(!row.contains("bvft"), "{row}");
    }
}
