//! What every algorithm's hyperparameter struct shares: the [`Hyperparams`] trait, the
//! limits, the range checks and the common defaults. Each struct lives beside its
//! training code (`bc.rs`, `bcq.rs`, ...), with the paper's defaults, so `- algo: bcq`
//! alone is a complete AH pair. YAML names are the field names.

use crate::error::{Error, Result};

/// The default hidden widths, `[64, 64]`.
pub(crate) fn hidden_64() -> Vec<usize> {
    vec![64, 64]
}
/// The default Adam learning rate, `1e-3`.
pub(crate) fn lr_default() -> f64 {
    1e-3
}
/// The default minibatch size in transitions, 64.
pub(crate) fn batch_64() -> usize {
    64
}

/// Passes over the data of the neural algorithms.
pub const MAX_EPOCHS: usize = 10_000;
/// Iterations of P-MDP and MOPO.
pub const MAX_ITERATIONS: usize = 1_000_000;
/// Models in an ensemble.
pub const MAX_ENSEMBLES: usize = 100;
/// Hidden layers of a network.
pub const MAX_LAYERS: usize = 8;
/// Minibatch size.
pub const MAX_BATCH: usize = 1_000_000;

/// What the registry asks of an algorithm's hyperparameter struct (beside serde, with the
/// paper's defaults): its range checks, run when a pipeline is loaded, and how its AH id
/// reads. Only `check` has no default.
pub trait Hyperparams {
    /// Whether the algorithm needs discrete observations (a tabular domain).
    const TABULAR_ONLY: bool = false;
    /// Whether the algorithm trains on continuous-control episodes (a gymnasium dataset)
    /// instead of a tabular or discrete-action dataset.
    const CONTINUOUS: bool = false;
    /// Whether the algorithm trains on a gymnasium dataset's episodes: the continuous
    /// algorithms, and `command`, whose program trains on either kind of data.
    const GYMNASIUM: bool = Self::CONTINUOUS;
    /// Parameters left out of the readable id ([`AlgoConfig::id`](super::AlgoConfig::id)).
    const ID_OMITS: &'static [&'static str] = &[];
    /// `Err(Error::Param)` naming the field that is out of range.
    fn check(&self) -> Result<()>;
    /// Appended to the readable id after the parameters (empty by default).
    fn id_suffix(&self) -> String {
        String::new()
    }
}

/// `epochs` in 1..=[`MAX_EPOCHS`].
pub(crate) fn epochs(n: usize) -> Result<()> {
    pos(
        "epochs",
        n > 0 && n <= MAX_EPOCHS,
        &format!("must be in 1..={MAX_EPOCHS}"),
    )
}
/// `iterations` in 1..=[`MAX_ITERATIONS`].
pub(crate) fn iterations(n: usize) -> Result<()> {
    pos(
        "iterations",
        n > 0 && n <= MAX_ITERATIONS,
        &format!("must be in 1..={MAX_ITERATIONS}"),
    )
}
/// `ensembles` in 1..=[`MAX_ENSEMBLES`].
pub(crate) fn ensembles(n: usize) -> Result<()> {
    pos(
        "ensembles",
        n > 0 && n <= MAX_ENSEMBLES,
        &format!("must be in 1..={MAX_ENSEMBLES}"),
    )
}
/// `batch` in 1..=[`MAX_BATCH`], or 0 too when `zero_ok`.
pub(crate) fn batch(n: usize, zero_ok: bool) -> Result<()> {
    pos(
        "batch",
        (zero_ok || n > 0) && n <= MAX_BATCH,
        &format!("must be in {}..={MAX_BATCH}", if zero_ok { 0 } else { 1 }),
    )
}

/// `Err(Error::Param)` of `field` with `msg` unless `ok`.
pub(crate) fn pos(field: &str, ok: bool, msg: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::Param {
            field: field.into(),
            msg: msg.into(),
        })
    }
}
/// `hidden`: 1 to [`MAX_LAYERS`] widths in 1..=4096.
pub(crate) fn hidden(h: &[usize]) -> Result<()> {
    pos(
        "hidden",
        !h.is_empty() && h.len() <= MAX_LAYERS && h.iter().all(|&w| w > 0 && w <= 4096),
        &format!("needs 1 to {MAX_LAYERS} widths in 1..=4096"),
    )
}
/// `field` in [0, 1).
pub(crate) fn prob(field: &str, x: f64) -> Result<()> {
    pos(field, (0.0..1.0).contains(&x), "must be in [0, 1)")
}
