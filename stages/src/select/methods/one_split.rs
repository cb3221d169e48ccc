use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, SplitSet};

/// `one-split`: the OPE score on RRS split 0 (in the figure procedure, on one drawn
/// split or half).
pub(crate) struct OneSplit;

impl Method for OneSplit {
    fn stem(&self) -> &'static str {
        "one-split"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        Needs::splits(1)
    }
    fn score(&self, _: usize, row: &AhScores, set: &SplitSet) -> f64 {
        super::rrs::mean_score(row, set)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("One-split")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::Selector;

    #[test]
    fn one_split_reads_split_0_only() {
        let s: Selector = "one-split".parse().unwrap();
        assert_eq!(s.required(), [crate::select::Evaluation::Split(0)]);
        assert_eq!(s.rrs_splits_used(), Some(1));
    }
}
