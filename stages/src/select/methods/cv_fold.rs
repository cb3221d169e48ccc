use super::mean;
use crate::select::selector::{Column, Count, Method, Needs};
use crate::select::{AhScores, Evaluation, SplitSet};

/// `cv-M`, `M >= 3`: the mean score over the folds of the `M`-fold partition (`cv-2` is
/// [`super::cv2::Cv2`], which comes first in the list).
pub(crate) struct CvFold;

impl Method for CvFold {
    fn stem(&self) -> &'static str {
        "cv"
    }
    fn count(&self) -> Option<Count> {
        Some(Count {
            letter: 'M',
            min: 2,
        })
    }
    fn needs(&self, m: usize) -> Needs {
        Needs {
            folds: Some(m),
            ..Needs::default()
        }
    }
    fn score(&self, m: usize, row: &AhScores, _: &SplitSet) -> f64 {
        mean((0..m).map(|j| row.get(Evaluation::Fold { m, j }).unwrap_or(f64::NAN)))
    }
    fn table_columns(&self) -> &'static [Column] {
        &[Column::Count(5, "CV-5")]
    }
}

#[cfg(test)]
mod tests {
    use crate::select::{Evaluation, Selector};

    #[test]
    fn cv_m_reads_its_folds_and_draws_no_splits() {
        let s: Selector = "cv-3".parse().unwrap();
        assert_eq!(
            s.required(),
            (0..3)
                .map(|j| Evaluation::Fold { m: 3, j })
                .collect::<Vec<_>>()
        );
        assert_eq!((s.folds_needed(), s.rrs_splits_used()), (Some(3), None));
        assert!("cv-1".parse::<Selector>().is_err());
    }
}
