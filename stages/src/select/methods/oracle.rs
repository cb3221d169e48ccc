use std::ops::Range;

use super::mean;
use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `oracle`: the best true value (of each pair retrained on all data), cross-fitted over
/// the retrain seeds. The maximum over hundreds of noisy means, picked and reported on the
/// same trainings, is biased upward (the winner's curse): it picks the pair whose mean
/// over the first half of the retrain seeds is best ([`halves`]) and reports that pair's
/// mean over the other half, which its pick did not see. With one retrain seed there is
/// no other half: it picks and reports on that seed, not cross-fitted (the report says
/// so).
pub(crate) struct Oracle;

/// The retrain seeds, of `n`, the oracle picks on and those it reports on: the first
/// `n / 2` and the rest; with fewer than 2, the same seeds for both.
pub(crate) fn halves(n: usize) -> (Range<usize>, Range<usize>) {
    if n < 2 {
        (0..n, 0..n)
    } else {
        (0..n / 2, n / 2..n)
    }
}

impl Method for Oracle {
    fn stem(&self) -> &'static str {
        "oracle"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        Needs {
            truth: true,
            ..Needs::default()
        }
    }
    fn score(&self, _: usize, row: &AhScores, _: &SplitSet) -> f64 {
        let (pick, _) = halves(row.true_values.len());
        if pick.is_empty() {
            return row.get(Evaluation::TrueValue).unwrap_or(f64::NAN);
        }
        mean(row.true_values[pick].iter().copied())
    }
    fn reported_seeds(&self, n: usize) -> Range<usize> {
        halves(n).1
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("Oracle")]
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::halves;
    use crate::select::{AhScores, Evaluation, ScoreTable, Selector, SplitPool, draws};

    #[test]
    fn the_oracle_reads_true_values_only() {
        let s: Selector = "oracle".parse().unwrap();
        assert_eq!(s.required(), [Evaluation::TrueValue]);
        assert!(s.needs_truth() && s.rrs_splits_used().is_none());
    }

    #[test]
    fn the_halves_of_the_retrain_seeds() {
        assert_eq!(halves(0), (0..0, 0..0));
        assert_eq!(halves(1), (0..1, 0..1));
        assert_eq!(halves(2), (0..1, 1..2));
        assert_eq!(halves(3), (0..1, 1..3));
        assert_eq!(halves(4), (0..2, 2..4));
        let s: Selector = "oracle".parse().unwrap();
        assert_eq!(s.reported_seeds(4), 2..4);
        // Every other selector reports on every seed.
        let r: Selector = "rrs-2".parse().unwrap();
        assert_eq!(r.reported_seeds(4), 0..4);
    }

    fn row(id: &str, values: &[f64]) -> AhScores {
        let mut r = AhScores::new(id);
        r.set_true_values(values.to_vec());
        r
    }

    /// The winner's curse by hand: ten pairs of equal value 1, each with one lucky or
    /// unlucky training on the first two seeds. The maximum of the means is the luckiest
    /// pair's (1.45), above every pair's value; the cross-fitted oracle picks that pair on
    /// seeds 0-1 and reports its mean on seeds 2-3 (1.0), which its pick never saw.
    #[test]
    fn the_cross_fitted_oracle_has_no_winners_curse() {
        let rows: Vec<AhScores> = (0..10)
            .map(|i| {
                let luck = 0.1 * i as f64;
                row(&format!("p{i}"), &[1.0 + 2.0 * luck, 1.0, 1.0, 1.0])
            })
            .collect();
        let table = ScoreTable { rows };
        let oracle: Selector = "oracle".parse().unwrap();
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(0);
        let c = oracle.select(&table, &mut rng).unwrap();
        assert_eq!(c.ah.0, "p9");
        // The in-sample maximum: mean of [2.8, 1, 1, 1].
        let in_sample = table.oracle_value().unwrap();
        assert!((in_sample - 1.45).abs() < 1e-12, "{in_sample}");
        // Picked on seeds 0-1 (mean 1.9), reported on seeds 2-3.
        assert!((c.score - 1.9).abs() < 1e-12, "{}", c.score);
        assert_eq!(c.true_value, Some(1.0));
        // The figure procedure reports the same, and still counts the pick as a best pair
        // (its mean over every seed is the table's best).
        let d = draws(&table, oracle, SplitPool::Splits, None, 5, &mut rng).unwrap();
        assert_eq!(d.draws.len(), 1);
        assert_eq!(d.draws[0].true_value, 1.0);
        assert!(d.draws[0].best);
        // A selector that reads no true value reports a pick by its mean over every seed.
        let mut t = table.clone();
        for r in &mut t.rows {
            r.splits = vec![if r.id.0 == "p3" { 1.0 } else { 0.0 }];
        }
        let c = "rrs-1"
            .parse::<Selector>()
            .unwrap()
            .select(&t, &mut rng)
            .unwrap();
        assert_eq!(c.ah.0, "p3");
        assert!((c.true_value.unwrap() - 1.15).abs() < 1e-12, "{c:?}");
    }

    /// With one retrain seed there is nothing to cross-fit with: the oracle picks and
    /// reports on that seed, the maximum of the table.
    #[test]
    fn one_retrain_seed_picks_and_reports_on_it() {
        let table = ScoreTable {
            rows: vec![row("a", &[1.0]), row("b", &[2.0])],
        };
        let oracle: Selector = "oracle".parse().unwrap();
        let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(0);
        let c = oracle.select(&table, &mut rng).unwrap();
        assert_eq!(
            (c.ah.0.as_str(), c.score, c.true_value),
            ("b", 2.0, Some(2.0))
        );
        // A row without per-seed values (an older table) is read by its mean.
        let mut r = AhScores::new("c");
        r.true_value = Some(3.0);
        let table = ScoreTable {
            rows: vec![row("a", &[1.0]), r],
        };
        let c = oracle.select(&table, &mut rng).unwrap();
        assert_eq!((c.ah.0.as_str(), c.true_value), ("c", Some(3.0)));
    }
}
