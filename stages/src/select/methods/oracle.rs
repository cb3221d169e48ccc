use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `oracle`: the best true value (of each pair retrained on all data).
pub(crate) struct Oracle;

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
        row.get(Evaluation::TrueValue).unwrap_or(f64::NAN)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("Oracle")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn the_oracle_reads_true_values_only() {
        let s: Selector = "oracle".parse().unwrap();
        assert_eq!(s.required(), [Evaluation::TrueValue]);
        assert!(s.needs_truth() && s.rrs_splits_used().is_none());
    }
}
