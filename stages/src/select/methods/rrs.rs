use super::mean;
use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `rrs-K` (SSR): the mean OPE score over the first `K` RRS splits (in the figure
/// procedure, over `K` drawn splits or halves).
pub(crate) struct Rrs;

/// The mean of the named RRS scores: `one-split` and `rrs-K` alike.
pub(crate) fn mean_score(row: &AhScores, set: &SplitSet) -> f64 {
    let get = |e| row.get(e).unwrap_or(f64::NAN);
    match set {
        SplitSet::Splits(ks) => mean(ks.iter().map(|&k| get(Evaluation::Split(k)))),
        SplitSet::Halves(es) => mean(es.iter().map(|&e| get(e))),
    }
}

impl Method for Rrs {
    fn stem(&self) -> &'static str {
        "rrs"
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
        mean_score(row, set)
    }
    fn is_ssr(&self) -> bool {
        true
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Count(2, "RRS-2"), Column::Count(5, "RRS-5")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn rrs_k_reads_the_first_k_splits() {
        let s: Selector = "rrs-3".parse().unwrap();
        assert_eq!(
            s.required(),
            (0..3).map(Evaluation::Split).collect::<Vec<_>>()
        );
        assert!(s.is_ssr() && !s.needs_swaps());
        assert!("rrs-0".parse::<Selector>().is_err());
    }
}
