//! A selector that exists only in test builds: `min-K`, the worst of the first `K` RRS
//! scores. It is this file and one line in [`super::METHODS`], and the test below runs it
//! through everything a shipped selector goes through: the pipeline check and its error
//! messages, planning, the select stage, the figure procedure, the report and the columns
//! of Table *alldomains*. If adding a selector needed an edit anywhere else, this test
//! would fail.

use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `min-K`: the minimum score over the first `K` RRS splits (or `K` drawn halves).
pub(crate) struct Dummy;

impl Method for Dummy {
    fn stem(&self) -> &'static str {
        "min"
    }
    fn count(&self) -> Option<Count> {
        Some(Count {
            letter: 'K',
            min: 1,
        })
    }
    fn needs(&self, k: usize) -> Needs {
        Needs::splits(k)
    }
    fn score(&self, _: usize, row: &AhScores, set: &SplitSet) -> f64 {
        let get = |e| row.get(e).unwrap_or(f64::NAN);
        let scores: Vec<f64> = match set {
            SplitSet::Splits(ks) => ks.iter().map(|&k| get(Evaluation::Split(k))).collect(),
            SplitSet::Halves(es) => es.iter().map(|&e| get(e)).collect(),
        };
        if scores.is_empty() || scores.iter().any(|x| x.is_nan()) {
            return f64::NAN;
        }
        scores.into_iter().fold(f64::INFINITY, f64::min)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Count(2, "MIN-2")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::Selector;

    fn pipeline(selectors: &str, repeats: usize) -> Result<crate::pipeline::Pipeline, String> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            format!(
                "name: dummy\nseed: 3\ndataset: {{env: sepsis-pomdp, trajectories: 40}}\n\
                 splits:\n  rrs: {{repeats: {repeats}}}\n\
                 algorithms:\n  - algo: pmdp\n    grid: {{beta: [0, 0.5]}}\n\
                 ope: wis\nselectors: [{selectors}]\nfigure: {{draws: 20}}\n"
            ),
        )
        .unwrap();
        crate::pipeline::load(&p).map_err(|e| e.to_string())
    }

    #[test]
    fn a_selector_in_one_file_runs_through_the_whole_pipeline() {
        // Names, parsing and the error message's list.
        let s: Selector = "min-2".parse().unwrap();
        assert_eq!((s.to_string(), s.rrs_needed()), ("min-2".into(), 2));
        let err = "mean-2".parse::<Selector>().unwrap_err().to_string();
        assert!(err.contains("min-K (K >= 1)"), "{err}");
        assert!(Selector::syntax().contains(&"min-K (K >= 1)".to_string()));
        // Validation: it needs its splits.
        let err = pipeline("min-4, oracle", 3).unwrap_err();
        assert!(err.contains("`min-4` needs 4 RRS split(s)"), "{err}");
        // Planning, the select stage, the figure procedure and the report.
        let p = pipeline("rrs-2, min-2, oracle", 3).unwrap();
        let e = p.expand().unwrap();
        let labels: Vec<&str> = e.dag.tasks().map(|t| t.label.as_str()).collect();
        assert!(labels.contains(&"select min-2"), "{labels:?}");
        let dir = tempfile::tempdir().unwrap();
        let runner = crate::testutil::run_expanded(&e, dir.path(), 1);
        let files = crate::testutil::report_files(&runner, &e);
        let methods = &files.files["methods.csv"];
        let order: Vec<&str> = methods
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        assert_eq!(order, ["rrs-2", "min-2", "oracle"], "{methods}");
        let summary_md = &files.files["summary.md"];
        assert!(summary_md.contains("| min-2 | `pmdp"), "{summary_md}");
        let selection = &files.files["selection.json"];
        assert!(selection.contains("\"min-2\""), "{selection}");
        // Table alldomains: its declared column follows the shipped ones, in `METHODS`'
        // order (what `flow report` hands the report), and holds its rows.
        let cols = crate::select::table_columns();
        let names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "one-split",
                "bca",
                "bvft-pi-x-fqe",
                "bvft-pi-plus-fqe",
                "cv-2",
                "cv-5",
                "nested-cv",
                "rrs-2",
                "rrs-5",
                "oracle",
                "min-2"
            ]
        );
        let min = cols.iter().find(|c| c.name == "min-2").unwrap();
        assert!(min.holds(&s.to_string()) && min.contends && min.latex == "MIN-2");
    }
}
