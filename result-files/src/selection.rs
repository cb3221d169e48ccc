//! `selection.json`: each selector's retrained choice in replicate 1.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::Error;

/// Selector name -> its choice, in name order.
pub type Selection = BTreeMap<String, Chosen>;

/// One selector's retrained choice. The fields are in name order, as the file has always
/// had them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chosen {
    /// The pair's id.
    pub ah: String,
    /// Its algorithm.
    pub algo: String,
    /// Its hyperparameters.
    pub params: serde_json::Value,
    /// Its selection score (`null` when not finite).
    pub score: f64,
    /// The retrained policy's true value, the mean over retrain seeds.
    pub true_value: Option<f64>,
    /// The true value of each retraining, by retrain seed.
    pub true_values: Vec<Option<f64>>,
}

/// The file: pretty JSON and a final newline.
pub fn selection_json(s: &Selection) -> Result<String, Error> {
    let mut text = serde_json::to_string_pretty(s).map_err(Error::Json)?;
    text.push('\n');
    Ok(text)
}
