//! The report's parameters.

use std::collections::BTreeMap;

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
    /// The replicates are `first_replicate..first_replicate + replicates` (from 0) of the
    /// pipeline's: a slice run in a sitting of its own (`flow run --replicates`). Left out
    /// of the key when 0, so a whole run's key is unchanged.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub first_replicate: u32,
    /// What the figure procedure draws from.
    pub pool: SplitPool,
    /// Draws per method and replicate.
    pub draws: usize,
    /// AH id -> the label the result files show it by (what the pipeline file writes),
    /// for the pairs whose label is not their id; empty (and left out of the key) when
    /// every label is its id.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub labels: BTreeMap<String, String>,
}

fn is_zero(x: &u32) -> bool {
    *x == 0
}

impl ReportParams {
    /// How the result files show the AH pair `id`.
    pub fn label(&self, id: &str) -> String {
        self.labels
            .get(id)
            .cloned()
            .unwrap_or_else(|| id.to_string())
    }
}
