//! Per-stage task counts, which the runner keeps and a run's summary reports.

use serde::Serialize;

/// Per-stage task counts of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StageCounts {
    /// Found in the cache.
    pub cached: usize,
    /// Computed by this run.
    pub executed: usize,
    /// Failed, or skipped because an input failed.
    pub failed: usize,
}
