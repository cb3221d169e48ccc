//! The report's parameters.

use serde::{Deserialize, Serialize};

use crate::ope::Estimator;
use crate::select::{Selector, SplitPool};
use crate::sim::Truth;

/// What the summary covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ReportParams {
    /// Selectors, in file order.
    pub selectors: Vec<Selector>,
    /// How true values were computed.
    pub truth: Truth,
    /// The estimator of every score.
    pub estimator: Estimator,
    /// Number of replicates.
    pub replicates: u32,
    /// What the figure procedure draws from.
    pub pool: SplitPool,
    /// Draws per method and replicate.
    pub draws: usize,
}
