//! Off-policy estimators and the BCa bootstrap.
//!
//! Brief overview: [`contributions`] runs an evaluation [`Policy`](crate::data::Policy) once
//! over a [`Dataset`](crate::data::Dataset) and keeps per-trajectory quantities
//! ([`Contributions`]); [`Contributions::estimate`] gives the estimate and
//! [`Contributions::estimate_on`] the estimate on any resample of trajectories, which is all
//! the BCa bootstrap needs. One file per estimator, named as users type it.
//!
//! Weights follow the authors' code (see `weights.rs`): cumulative products clipped
//! element-wise to `[1e-16, 1e3]`, the last weight carried past a trajectory's end.
//! FQE (`fqe.rs`) is tabular on tabular domains and linear on the features of continuous
//! ones (TutorBot); WDR uses that model. Model-based contributions hold the values of a
//! model fitted once on the full evaluation data, which every bootstrap resample reuses.
//!
//! [`bca_bound`] draws `B` resamples of trajectory indices from a passed ChaCha stream and
//! applies the pure [`bca_lower_bound`] formula (documented in `bca.rs`).
//!
//! ```
//! use flow_stages::data::{Dataset, DomainKind, Policy, Step, Trajectory};
//! use flow_stages::ope::{BcaConfig, Estimator, OpeConfig, bca_bound, contributions};
//! use rand::SeedableRng;
//!
//! let step = |action, reward| Step {
//!     obs: 0,
//!     features: vec![],
//!     action,
//!     reward,
//!     behavior: vec![0.5, 0.5],
//!     full_state: None,
//! };
//! let data = Dataset {
//!     domain: DomainKind::Chain,
//!     trajectories: (0..10)
//!         .map(|id| Trajectory { id, steps: vec![step(id % 2, f64::from(id % 3))] })
//!         .collect(),
//! };
//! let pi = Policy::uniform_table(6, 2);
//! let c = contributions(Estimator::Wis, &data, &pi, &OpeConfig::default())?;
//! assert_eq!(c.estimate(), 0.9); // the behaviour policy: WIS is the mean return
//! let mut rng = rand_chacha::ChaCha20Rng::seed_from_u64(0);
//! let bound = bca_bound(&c, &BcaConfig::default(), &mut rng)?;
//! assert!(bound.lower <= c.estimate());
//! # Ok::<(), flow_stages::Error>(())
//! ```

mod bca;
mod bvft;
mod config;
mod contributions;
mod cwpdis;
#[cfg(test)]
mod dummy;
mod estimator;
mod fqe;
mod is;
mod normal;
mod pdis;
mod terms;
mod wdr;
mod weights;
mod wis;

pub use bca::{
    BcaBound, BcaConfig, Quantile, bca_bound, bca_lower_bound, bca_lower_bound_with, bca_parts,
};
pub(crate) use bvft::{
    FqeFit, FqeVariant, RESOLUTIONS, argmin as bvft_argmin, candidate as bvft_candidate,
    default_variants as bvft_fqe_variants, fit_variants as bvft_fit_variants,
    losses as bvft_losses,
};
pub use config::OpeConfig;
pub use contributions::{Contributions, contributions, estimate};
pub use estimator::Estimator;
pub use normal::{norm_cdf, norm_ppf};
pub use terms::Terms;
pub use weights::{Clip, DEFAULT_CLIP, effective_sample_size};
