use super::mean;
use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `nested-cv-K`: the mean over the first `K` RRS splits of
/// `s_i = (split i + swap i) / 2`.
pub(crate) struct NestedCv;

/// The mean over the named splits of each split's score and its swap's: `cv-2` and
/// `nested-cv-K` alike.
pub(crate) fn pair_mean(row: &AhScores, set: &SplitSet) -> f64 {
    let get = |e| row.get(e).unwrap_or(f64::NAN);
    let pair = |k| (get(Evaluation::Split(k)) + get(Evaluation::Swap(k))) / 2.0;
    match set {
        SplitSet::Splits(ks) => mean(ks.iter().map(|&k| pair(k))),
        SplitSet::Halves(es) => mean(es.iter().map(|e| match e {
            Evaluation::Split(k) | Evaluation::Swap(k) => pair(*k),
            _ => f64::NAN,
        })),
    }
}

impl Method for NestedCv {
    fn stem(&self) -> &'static str {
        "nested-cv"
    }
    fn count(&self) -> Option<Count> {
        Some(Count {
            letter: 'K',
            min: 1,
        })
    }
    fn needs(&self, k: usize) -> Needs {
        Needs {
            swaps: true,
            ..Needs::splits(k)
        }
    }
    fn score(&self, _: usize, row: &AhScores, set: &SplitSet) -> f64 {
        pair_mean(row, set)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::AnyCount("Nested CV")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn nested_cv_k_reads_k_splits_and_their_swaps() {
        let s: Selector = "nested-cv-2".parse().unwrap();
        assert_eq!(
            s.required(),
            [
                Evaluation::Split(0),
                Evaluation::Split(1),
                Evaluation::Swap(0),
                Evaluation::Swap(1)
            ]
        );
    }
}
