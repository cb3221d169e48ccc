use super::mean;
use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `bca`: the BCa bootstrap lower bound of the score on split 0 (in the figure
/// procedure, on one drawn half).
pub(crate) struct Bca;

impl Method for Bca {
    fn stem(&self) -> &'static str {
        "bca"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        Needs {
            bca: true,
            ..Needs::splits(1)
        }
    }
    fn score(&self, _: usize, row: &AhScores, set: &SplitSet) -> f64 {
        let get = |e| row.get(e).unwrap_or(f64::NAN);
        match set {
            SplitSet::Splits(ks) => mean(ks.iter().map(|&k| get(Evaluation::BcaSplit(k)))),
            SplitSet::Halves(es) => mean(es.iter().map(|e| match e {
                Evaluation::Split(k) => get(Evaluation::BcaSplit(*k)),
                Evaluation::Swap(k) => get(Evaluation::BcaSwap(*k)),
                _ => f64::NAN,
            })),
        }
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("BCa (LB)")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn bca_reads_the_bound_of_split_0() {
        let s: Selector = "bca".parse().unwrap();
        assert_eq!(s.required(), [Evaluation::BcaSplit(0)]);
        assert!(s.needs_bca());
    }
}
