//! Selection procedures over score tables and their quality measures.
//!
//! Brief overview: a [`ScoreTable`] holds, per AH pair ([`AhId`]), its OPE score on every
//! subset evaluation ([`Evaluation`]): RRS splits, their swaps, M-fold CV folds, the BCa
//! lower bounds of the RRS scores, and the true value of the pair retrained on all data
//! (mean over retrain seeds). A [`Selector`] (`one-split`, `bca`, `cv-2`, `cv-M`,
//! `nested-cv-K`, `rrs-K`, `oracle`) scores each row and picks the best ([`Choice`]):
//! higher score first, ties drawn from the caller's seeded stream, NaN never wins.
//! [`regret`], [`top_k_regret`] and [`correlations`] measure the choice and the ranking
//! against the true values; [`draws`] is the paper's figure procedure.
//!
//! ```
//! use flow_stages::select::{AhScores, ScoreTable, Selector, regret};
//! use rand::SeedableRng;
//!
//! let mut ties = rand_chacha::ChaCha20Rng::seed_from_u64(0);
//! let row = |id: &str, splits: Vec<f64>, truth: f64| AhScores {
//!     splits,
//!     true_value: Some(truth),
//!     ..AhScores::new(id)
//! };
//! let table = ScoreTable {
//!     rows: vec![row("bc", vec![0.9, 0.1], 0.2), row("bcq", vec![0.5, 0.6], 0.7)],
//! };
//! let sel: Selector = "rrs-2".parse()?;
//! let choice = sel.select(&table, &mut ties)?; // means 0.5 and 0.55
//! assert_eq!(choice.ah.0, "bcq");
//! assert_eq!(regret(&table, &choice)?, 0.0);
//! let one: Selector = "one-split".parse()?;
//! assert!((regret(&table, &one.select(&table, &mut ties)?)? - 0.5).abs() < 1e-12);
//! # Ok::<(), flow_stages::Error>(())
//! ```

mod figure;
mod measure;
mod methods;
mod selector;
mod table;

pub use figure::{Draw, DrawSummary, MethodDraws, SplitPool, draws, mean_sd, quantile};
pub use measure::{Correlations, correlations, kendall_tau_b, regret, spearman_rho, top_k_regret};
pub use selector::{Choice, Needs, Selector, SplitSet, table_columns};
pub use table::{AhId, AhScores, BvftStrategy, Evaluation, ScoreTable};
