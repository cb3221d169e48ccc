//! Selection procedures over score tables and their quality measures.
//!
//! Brief overview: a [`ScoreTable`] holds, per AH pair ([`AhId`]), its OPE score on every
//! subset evaluation ([`Evaluation`]): RRS splits, their swaps, M-fold CV folds, the BCa
//! lower bound on split 0, and the true value of the pair retrained on all data. A
//! [`Selector`] (`one-split`, `bca`, `cv-2`, `cv-M`, `nested-cv-K`, `rrs-K`, `oracle`)
//! scores each row and picks the best ([`Choice`]): higher score first, ties to the
//! lexicographically smallest id, NaN never wins. [`regret`], [`top_k_regret`] and
//! [`correlations`] measure the choice and the ranking against the true values;
//! [`resampled_true_value`] is the paper's figure procedure.

mod measure;
mod resample;
mod selector;
mod table;

pub use measure::{Correlations, correlations, kendall_tau_b, regret, spearman_rho, top_k_regret};
pub use resample::resampled_true_value;
pub use selector::{Choice, Selector};
pub use table::{AhId, AhScores, Evaluation, ScoreTable};
