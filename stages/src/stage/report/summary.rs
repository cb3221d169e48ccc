//! `summary.md`: the chosen pairs and the figure procedure's numbers, as Markdown tables.

use std::fmt::Write as _;

use flow_results::ReplicateRow;

use super::paired::Paired;
use super::params::ReportParams;
use super::replicate::Summaries;
use super::stats::{over, t975};
use crate::select::{DrawSummary, SplitPool};
use crate::sim::Truth;

/// The whole file: the first replicate's table (`first`: its row per selector), the
/// replicates' table and the paired differences (with 2 or more), and the notes.
pub(super) fn summary_md(
    p: &ReportParams,
    first: &[Option<&ReplicateRow>],
    summaries: &Summaries,
    paired: &[Paired],
) -> String {
    let any = first.iter().flatten().next();
    let mut md = choices(p, first, summaries);
    let _ = writeln!(
        md,
        "\nChosen AH and true value: the method's pick on its default splits, retrained on all data (mean ± sd over {} retrain seed(s)). Resampled: mean true value of the pick over {} draws of the splits the method sees from one pool of {} (± its standard error), with the 5-95% range of the draws; p_best: the fraction of draws picking a pair with the best true value; split failure: the fraction of draws where no drawn split holds a best-return trajectory on both sides (Theorem 1; blank when only one trajectory has the best return). `methods.csv` has the same per method.",
        first
            .first()
            .copied()
            .flatten()
            .map(|r| r.seeds)
            .unwrap_or(1)
            .max(1),
        p.draws,
        match p.pool {
            SplitPool::Halves => "every split and its swap",
            SplitPool::Splits => "the splits",
        }
    );
    if p.selectors.iter().any(|s| s.needs_truth()) {
        md.push_str(&oracle_note(any.map(|r| r.table_seeds).unwrap_or(0)));
    }
    if p.replicates >= 2 {
        md.push_str(&over_replicates(p, summaries, paired));
    } else {
        let _ = writeln!(
            md,
            "\nThe ± and 5-95% above are over draws of the splits on one dataset with one training per pair: they leave out dataset and training noise, so they cannot say whether two methods differ. `replicates: N` (N >= 2) measures that."
        );
    }
    if p.truth == Truth::None {
        let _ = writeln!(
            md,
            "\nNo true values: the data are logged, not simulated (`truth: none`)."
        );
    }
    md
}

/// How the oracle's value was found: cross-fitted over the retrain seeds, or not (one
/// seed); `n` is the fewest true values of any pair of the table.
fn oracle_note(n: usize) -> String {
    let oracle: crate::select::Selector = "oracle".parse().expect("the oracle is a selector");
    let report = oracle.reported_seeds(n);
    if n >= 2 {
        format!(
            "\nOracle: cross-fitted. It picks the pair with the best mean true value over retrain seed(s) 1-{} and reports that pair's mean over seed(s) {}-{}, which its pick did not see (so its value is not the maximum of noisy means).\n",
            report.start,
            report.start + 1,
            report.end
        )
    } else {
        "\nOracle: not cross-fitted. With one retrain seed it picks and reports on the same training, so its value is the maximum of noisy values and biased upward; `retrain: {seeds: 2}` or more cross-fits it.\n".to_string()
    }
}

/// The first replicate's table: one row per selector, its retrained choice and its draws.
fn choices(p: &ReportParams, first: &[Option<&ReplicateRow>], summaries: &Summaries) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| selector | chosen AH | score ({}) | true value | regret | resampled | 5-95% | p_best | split failure | kendall | spearman |",
        p.estimator
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for (i, &s) in p.selectors.iter().enumerate() {
        let Some(r) = first.get(i).copied().flatten() else {
            continue;
        };
        let tv = match (r.deployed_mean, r.deployed_sd) {
            (Some(m), Some(sd)) => format!("{m:.4} ± {sd:.4}"),
            (Some(m), None) => format!("{m:.4}"),
            _ => "-".into(),
        };
        let regret = match (r.oracle, r.deployed_mean) {
            (Some(o), Some(v)) => format!("{:.4}", o - v),
            _ => "-".into(),
        };
        let (kt, sr) = match (r.kendall, r.spearman) {
            (Some(k), Some(s)) => (fmt3(k), fmt3(s)),
            _ => ("-".into(), "-".into()),
        };
        let (res, range, pb, fail) = draws_cells(summaries[i].first().copied().flatten());
        let tie = if r.tied > 1 {
            format!(" (tie of {})", r.tied)
        } else {
            String::new()
        };
        let _ = writeln!(
            md,
            "| {s} | {}{tie} | {:.4} | {tv} | {regret} | {res} | {range} | {pb} | {fail} | {kt} | {sr} |",
            code(&r.chosen),
            r.score.unwrap_or(f64::NAN)
        );
    }
    md
}

/// The resampled mean, the 5-95% range, p_best and the split failure of one replicate's
/// draws (`-` without).
fn draws_cells(x: Option<DrawSummary>) -> (String, String, String, String) {
    let Some(x) = x else {
        return ("-".into(), "-".into(), "-".into(), "-".into());
    };
    let res = match x.se {
        Some(se) => format!("{:.4} ± {se:.4}", x.mean),
        None => format!("{:.4}", x.mean),
    };
    (
        res,
        format!("{:.4} to {:.4}", x.p05, x.p95),
        format!("{:.3}", x.p_best),
        x.split_failure
            .map(|f| format!("{f:.3}"))
            .unwrap_or_else(|| "-".into()),
    )
}

/// The means over replicates and the paired differences.
fn over_replicates(p: &ReportParams, summaries: &Summaries, paired: &[Paired]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "\n## Over {} replicates{}\n\n| selector | resampled mean | 95% interval | regret | p_best |\n|---|---|---|---|---|",
        p.replicates,
        if p.first_replicate > 0 {
            format!(
                " ({}-{})",
                p.first_replicate + 1,
                p.first_replicate + p.replicates
            )
        } else {
            String::new()
        }
    );
    for (i, s) in p.selectors.iter().enumerate() {
        let Some(sums) = summaries[i].iter().copied().collect::<Option<Vec<_>>>() else {
            continue;
        };
        let col = |f: &dyn Fn(&DrawSummary) -> f64| {
            let v: Vec<f64> = sums.iter().map(f).collect();
            let (m, se) = over(&v);
            format!("{m:.4} ± {}", f4(se))
        };
        let means: Vec<f64> = sums.iter().map(|x| x.mean).collect();
        let interval = match over(&means) {
            (m, Some(se)) => {
                let h = t975(means.len() - 1) * se;
                format!("{} to {}", f4(Some(m - h)), f4(Some(m + h)))
            }
            _ => "-".into(),
        };
        let _ = writeln!(
            md,
            "| {s} | {} | {interval} | {} | {} |",
            col(&|x| x.mean),
            col(&|x| x.regret),
            col(&|x| x.p_best)
        );
    }
    if !paired.is_empty() {
        let _ = writeln!(
            md,
            "\n| paired difference | mean | 95% interval |\n|---|---|---|"
        );
        for x in paired {
            let _ = writeln!(
                md,
                "| {} - {} | {:.4} | {} to {} |",
                x.method,
                x.baseline,
                x.mean,
                f4(Some(x.lo)),
                f4(Some(x.hi))
            );
        }
    }
    let _ = writeln!(
        md,
        "\nEach cell: mean over replicates ± standard error over replicates. Each replicate is a new dataset (of a CSV: a new splitting) with its own trainings, so these intervals hold dataset and training noise, which the table above (replicate {} alone) does not. A paired difference compares the resampled means of two methods replicate by replicate (Student-t interval).",
        p.first_replicate + 1
    );
    md.push_str(&verdict(paired));
    md
}

/// In words: which paired differences are outside noise (their 95% interval excludes 0)
/// and which are within it, and how many of the former chance alone would give.
fn verdict(paired: &[Paired]) -> String {
    if paired.is_empty() {
        return String::new();
    }
    let name = |x: &Paired| format!("{} - {}", x.method, x.baseline);
    let (outside, within): (Vec<&Paired>, Vec<&Paired>) =
        paired.iter().partition(|x| x.lo > 0.0 || x.hi < 0.0);
    let list = |xs: &[&Paired]| {
        if xs.is_empty() {
            "none".to_string()
        } else {
            xs.iter().map(|x| name(x)).collect::<Vec<_>>().join(", ")
        }
    };
    format!(
        "\nOutside noise (95% interval excludes 0): {}. Within noise (interval holds 0): {}. \
         Of {} comparisons at 95% each, about {:.2} would exclude 0 by chance alone if no two \
         methods differed, so read a lone exclusion with care.\n",
        list(&outside),
        list(&within),
        paired.len(),
        paired.len() as f64 * 0.05
    )
}

/// `text` as a code span in a table cell: a line break becomes a space (it would end the
/// row), `|` is escaped (it would end the cell, even inside a code span), and a text
/// holding backticks gets a fence one longer than its longest run, padded with spaces.
fn code(text: &str) -> String {
    let text = text.replace(['\r', '\n'], " ").replace('|', "\\|");
    let mut longest = 0;
    let mut run = 0;
    for c in text.chars() {
        run = if c == '`' { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    let fence = "`".repeat(longest + 1);
    if longest == 0 {
        format!("{fence}{text}{fence}")
    } else {
        format!("{fence} {text} {fence}")
    }
}

fn f4(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.4}"),
        _ => "-".into(),
    }
}

fn fmt3(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3}")
    } else {
        "-".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plain_id_is_one_code_span_as_before() {
        assert_eq!(
            code("bc{epochs=1,hidden=[16,16]}"),
            "`bc{epochs=1,hidden=[16,16]}`"
        );
    }

    #[test]
    fn pipes_newlines_and_backticks_cannot_break_the_table() {
        assert_eq!(code("cmd{sep=a|b}"), "`cmd{sep=a\\|b}`");
        assert_eq!(
            code("cmd{s=line 1\nline 2\r\n}"),
            "`cmd{s=line 1 line 2  }`"
        );
        assert_eq!(code("cmd{q=`x`}"), "`` cmd{q=`x`} ``");
        assert_eq!(code("cmd{q=a``b}"), "``` cmd{q=a``b} ```");
        // A row of such a cell still has its 11 cells.
        let row = format!("| rrs-5 | {} | 1 |", code("a|b`c\nd"));
        assert!(!row.contains('\n'), "{row}");
        let unescaped = row.replace("\\|", "");
        assert_eq!(unescaped.matches('|').count(), 4, "{row}");
    }

    #[test]
    fn the_verdict_names_what_is_outside_noise_and_what_chance_would_give() {
        let pair = |m: &str, b: &str, lo: f64, hi: f64| Paired {
            method: m.parse().unwrap(),
            baseline: b.parse().unwrap(),
            n: 5,
            mean: (lo + hi) / 2.0,
            se: (hi - lo) / 4.0,
            lo,
            hi,
        };
        let v = verdict(&[
            pair("rrs-5", "cv-5", 0.01, 0.2),
            pair("rrs-5", "one-split", -0.1, 0.3),
            pair("rrs-5", "bca", -0.4, -0.02),
        ]);
        assert!(
            v.contains("Outside noise (95% interval excludes 0): rrs-5 - cv-5, rrs-5 - bca."),
            "{v}"
        );
        assert!(
            v.contains("Within noise (interval holds 0): rrs-5 - one-split."),
            "{v}"
        );
        assert!(
            v.contains("Of 3 comparisons at 95% each, about 0.15 would"),
            "{v}"
        );
        assert_eq!(verdict(&[]), "");
    }
}
