//! What the report reads: a pipeline's name, its dataset and the files of its `report` task
//! (`scores.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `paired.csv`), parsed into rows.

use std::collections::BTreeMap;

pub(crate) use flow_results::{DrawRow, HeatRow, MethodRow, PairedRow, ScoreRow};
use flow_results::{ResultFile, TableColumn, from_csv};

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
    /// The columns of Table *alldomains* that every selector flow knows declares, in the
    /// selectors' order (`flow_stages::select::table_columns()`): the table shows each, then
    /// a column for any other selector a pipeline lists.
    pub columns: Vec<TableColumn>,
}

/// A pipeline's parsed files.
#[derive(Debug, Clone)]
pub(crate) struct Tables {
    pub name: String,
    pub domain: String,
    pub trajectories: Option<usize>,
    pub columns: Vec<TableColumn>,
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
            columns: p.columns.clone(),
            scores: rows(p, true)?,
            methods: rows(p, false)?,
            draws: rows(p, false)?,
            heatmap: rows(p, false)?,
            paired: rows(p, false)?,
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

/// The rows of `T`'s file; none when it is absent and not `required`.
fn rows<T: ResultFile>(p: &PipelineInput, required: bool) -> Result<Vec<T>, Error> {
    let Some(text) = p.files.get(T::FILE) else {
        return if required {
            Err(Error::MissingFile {
                pipeline: p.name.clone(),
                file: T::FILE.to_string(),
            })
        } else {
            Ok(Vec::new())
        };
    };
    from_csv(text).map_err(|source| Error::Csv {
        pipeline: p.name.clone(),
        file: T::FILE.to_string(),
        source,
    })
}
