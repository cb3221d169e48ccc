//! What the report reads: a pipeline's name, its dataset and the files of its `report` task
//! (`scores.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `paired.csv`), parsed into rows.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde::de::DeserializeOwned;

use crate::Error;

/// One pipeline's results, as `flow run` wrote them to `results/<name>/`.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineInput {
    /// The pipeline's name.
    pub name: String,
    /// Its dataset's domain (`sepsis-pomdp`, ...; `csv` for a data file).
    pub domain: String,
    /// Its dataset's number of trajectories, where known.
    pub trajectories: Option<usize>,
    /// File name -> content: the pipeline's report artifact.
    pub files: BTreeMap<String, String>,
}

/// A row of `scores.csv`: one training of one AH pair.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub(crate) struct ScoreRow {
    pub ah: String,
    pub algo: String,
    pub train: String,
    #[allow(dead_code)]
    pub eval: String,
    pub estimate: Option<f64>,
    #[allow(dead_code)]
    pub bca_lower: Option<f64>,
    pub true_value: Option<f64>,
}

/// A row of `methods.csv`: one selector, summarised over the figure procedure's draws
/// (`resampled_*`, `p_best`, `regret_*`, `split_failure`) and over retrain seeds
/// (`deployed_*`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub(crate) struct MethodRow {
    pub selector: String,
    pub splits: Option<u32>,
    pub replicates: Option<u32>,
    pub draws: Option<u32>,
    pub resampled_mean: Option<f64>,
    pub resampled_se: Option<f64>,
    #[allow(dead_code)]
    pub resampled_p05: Option<f64>,
    #[allow(dead_code)]
    pub resampled_p95: Option<f64>,
    pub p_best: Option<f64>,
    pub p_best_se: Option<f64>,
    #[allow(dead_code)]
    pub regret_mean: Option<f64>,
    #[allow(dead_code)]
    pub regret_se: Option<f64>,
    pub split_failure: Option<f64>,
    pub deployed_ah: Option<String>,
    pub deployed_mean: Option<f64>,
    pub deployed_sd: Option<f64>,
}

/// A row of `draws.csv`: one draw of the figure procedure.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub(crate) struct DrawRow {
    pub replicate: u32,
    pub selector: String,
    #[allow(dead_code)]
    pub draw: u32,
    #[allow(dead_code)]
    pub ah: String,
    pub true_value: f64,
    pub best: u8,
}

/// A row of `heatmap.csv`: how often RRS with `k` splits picked `ah`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub(crate) struct HeatRow {
    pub replicate: u32,
    pub k: u32,
    pub ah: String,
    pub true_value: f64,
    pub count: u64,
    pub draws: u64,
}

/// A row of `paired.csv`: a method against a baseline over replicates.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub(crate) struct PairedRow {
    pub method: String,
    pub baseline: String,
    pub n: u32,
    pub mean_diff: f64,
    pub se: Option<f64>,
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
}

/// A pipeline's parsed files.
#[derive(Debug, Clone)]
pub(crate) struct Tables {
    pub name: String,
    pub domain: String,
    pub trajectories: Option<usize>,
    pub scores: Vec<ScoreRow>,
    pub methods: Vec<MethodRow>,
    pub draws: Vec<DrawRow>,
    pub heatmap: Vec<HeatRow>,
    pub paired: Vec<PairedRow>,
}

impl Tables {
    /// Parses the files. `scores.csv` is required; the rest may be absent (no `paired.csv`
    /// with one replicate), and the figures drawn from them are then left out.
    pub(crate) fn read(p: &PipelineInput) -> Result<Tables, Error> {
        Ok(Tables {
            name: p.name.clone(),
            domain: p.domain.clone(),
            trajectories: p.trajectories,
            scores: rows(p, "scores.csv", true)?,
            methods: rows(p, "methods.csv", false)?,
            draws: rows(p, "draws.csv", false)?,
            heatmap: rows(p, "heatmap.csv", false)?,
            paired: rows(p, "paired.csv", false)?,
        })
    }

    /// The selectors in pipeline order (the order of `methods.csv`).
    pub(crate) fn selectors(&self) -> Vec<&str> {
        self.methods.iter().map(|m| m.selector.as_str()).collect()
    }

    /// The algorithms of `scores.csv`, sorted: an algorithm's index is its colour in every
    /// figure.
    pub(crate) fn algos(&self) -> Vec<String> {
        let mut a: Vec<String> = self.scores.iter().map(|r| r.algo.clone()).collect();
        a.sort();
        a.dedup();
        a
    }

    /// `methods.csv`'s row of a selector.
    pub(crate) fn method(&self, selector: &str) -> Option<&MethodRow> {
        self.methods.iter().find(|m| m.selector == selector)
    }
}

fn rows<T: DeserializeOwned>(
    p: &PipelineInput,
    file: &str,
    required: bool,
) -> Result<Vec<T>, Error> {
    let Some(text) = p.files.get(file) else {
        return if required {
            Err(Error::MissingFile {
                pipeline: p.name.clone(),
                file: file.to_string(),
            })
        } else {
            Ok(Vec::new())
        };
    };
    csv::Reader::from_reader(text.as_bytes())
        .deserialize()
        .collect::<Result<Vec<T>, _>>()
        .map_err(|source| Error::Csv {
            pipeline: p.name.clone(),
            file: file.to_string(),
            source,
        })
}
