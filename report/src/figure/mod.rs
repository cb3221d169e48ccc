//! One file per figure or table of the report.

pub(crate) mod alldomains;
pub(crate) mod heatmap;
pub(crate) mod methods;
pub(crate) mod paired;
pub(crate) mod retrain;
pub(crate) mod selection;
pub(crate) mod size;
pub(crate) mod theorem;
pub(crate) mod variation;
