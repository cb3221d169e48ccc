use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, SplitSet};

/// `cv-2`: the mean of split 0's score and its swap's (2-fold CV on the first RRS split).
pub(crate) struct Cv2;

impl Method for Cv2 {
    fn stem(&self) -> &'static str {
        "cv-2"
    }
    fn count(&self) -> Option<Count> {
        None
    }
    fn needs(&self, _: usize) -> Needs {
        Needs {
            swaps: true,
            ..Needs::splits(1)
        }
    }
    fn score(&self, _: usize, row: &AhScores, set: &SplitSet) -> f64 {
        super::nested_cv::pair_mean(row, set)
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Own("CV-2")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn cv_2_reads_split_0_and_its_swap() {
        let s: Selector = "cv-2".parse().unwrap();
        assert_eq!(s.required(), [Evaluation::Split(0), Evaluation::Swap(0)]);
        assert_eq!(s.folds_needed(), None);
    }
}
