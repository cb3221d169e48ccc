//! The settings shared by the estimators.

use serde::{Deserialize, Serialize};

use super::weights::{Clip, DEFAULT_CLIP};
use crate::{Error, Result};

/// Settings shared by the estimators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpeConfig {
    /// Discount of the estimated return. 1.0: the paper reports undiscounted returns.
    pub gamma: f64,
    /// Bounds of the cumulative importance weights, `(lo, hi)`; the authors' `[1e-16, 1e3]`.
    pub clip: Clip,
    /// Maximum sweeps of fitted Q evaluation (FQE and WDR).
    pub fqe_iterations: usize,
    /// FQE stops early once no Q value moves by more than this.
    pub fqe_tolerance: f64,
    /// Ridge penalty of linear FQE on continuous features (TutorBot).
    pub fqe_ridge: f64,
}

impl Default for OpeConfig {
    fn default() -> Self {
        OpeConfig {
            gamma: 1.0,
            clip: DEFAULT_CLIP,
            fqe_iterations: 200,
            fqe_tolerance: 1e-10,
            fqe_ridge: 1e-3,
        }
    }
}

impl OpeConfig {
    /// `Err(Error::Param)` naming the setting out of range.
    pub(super) fn validate(&self) -> Result<()> {
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::Param {
                field: "gamma".into(),
                msg: format!("must lie in (0, 1], got {}", self.gamma),
            });
        }
        if self.fqe_iterations == 0 {
            return Err(Error::Param {
                field: "fqe_iterations".into(),
                msg: "must be at least 1".into(),
            });
        }
        if !(self.fqe_ridge >= 0.0 && self.fqe_tolerance >= 0.0) {
            return Err(Error::Param {
                field: "fqe_ridge".into(),
                msg: "ridge and tolerance must be non-negative".into(),
            });
        }
        Ok(())
    }
}
