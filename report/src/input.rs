//! What the report reads: a pipeline's name, its dataset and the files of its `report` task
//! (`scores.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `paired.csv`), parsed into rows;
//! `scores.csv`, which holds every training of every replicate, into the per-pair sums the
//! figures draw ([`PairScores`]) while it is read.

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
    pub scores: Vec<PairScores>,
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
            scores: pair_scores(p)?,
            methods: rows(p)?,
            draws: rows(p)?,
            heatmap: rows(p)?,
            paired: rows(p)?,
        })
    }

    /// The selectors in pipeline order (the order of `methods.csv`).
    pub(crate) fn selectors(&self) -> Vec<&str> {
        self.methods.iter().map(|m| m.selector.as_str()).collect()
    }

    /// The algorithms of `scores.csv`, sorted: an algorithm's index is its colour in every
    /// figure.
    pub(crate) fn algos(&self) -> Vec<String> {
        let mut a: Vec<String> = self.scores.iter().map(|s| s.algo.clone()).collect();
        a.sort();
        a.dedup();
        a
    }

    /// `methods.csv`'s row of a selector.
    pub(crate) fn method(&self, selector: &str) -> Option<&MethodRow> {
        self.methods.iter().find(|m| m.selector == selector)
    }
}

/// What the figures read of one AH pair's rows of `scores.csv`, over every replicate.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PairScores {
    pub ah: String,
    /// The algorithm of its first row.
    pub algo: String,
    /// The OPE estimates of its trainings on RRS halves (`rrs-*` rows that have one).
    pub rrs_estimates: Vec<f64>,
    /// The true values of those trainings (the rows that have one).
    pub rrs_true: Vec<f64>,
    /// The true value of its last all-data training (`all` row), as that row has it.
    pub all_true: Option<f64>,
}

/// `scores.csv` (required) gathered into [`PairScores`], in the order pairs first appear.
/// The rows are read one at a time and dropped: the file holds 15,660 trainings a
/// replicate on the paper grid, and holding them all made the report's memory grow with
/// the number of replicates (BENCHMARKS.md section 12).
fn pair_scores(p: &PipelineInput) -> Result<Vec<PairScores>, Error> {
    let text = p
        .files
        .get(ScoreRow::FILE)
        .ok_or_else(|| Error::MissingFile {
            pipeline: p.name.clone(),
            file: ScoreRow::FILE.to_string(),
        })?;
    let mut pairs: Vec<PairScores> = Vec::new();
    let mut at: BTreeMap<String, usize> = BTreeMap::new();
    for row in csv::Reader::from_reader(text.as_bytes()).deserialize::<ScoreRow>() {
        let r = row.map_err(|source| Error::Csv {
            pipeline: p.name.clone(),
            file: ScoreRow::FILE.to_string(),
            source,
        })?;
        // The pair's slot; a new pair takes the row's own strings (no copy per row).
        let i = match at.get(&r.ah) {
            Some(&i) => i,
            None => {
                at.insert(r.ah.clone(), pairs.len());
                pairs.push(PairScores {
                    ah: r.ah,
                    algo: r.algo,
                    rrs_estimates: Vec::new(),
                    rrs_true: Vec::new(),
                    all_true: None,
                });
                pairs.len() - 1
            }
        };
        let pair = &mut pairs[i];
        if r.train == "all" {
            pair.all_true = r.true_value;
        } else if r.train.starts_with("rrs-") {
            pair.rrs_estimates.extend(r.estimate);
            pair.rrs_true.extend(r.true_value);
        }
    }
    Ok(pairs)
}

/// The rows of `T`'s file; none when it is absent.
fn rows<T: ResultFile>(p: &PipelineInput) -> Result<Vec<T>, Error> {
    let Some(text) = p.files.get(T::FILE) else {
        return Ok(Vec::new());
    };
    from_csv(text).map_err(|source| Error::Csv {
        pipeline: p.name.clone(),
        file: T::FILE.to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use flow_results::to_csv;

    fn row(
        ah: &str,
        train: &str,
        estimate: Option<f64>,
        truth: Option<f64>,
        rep: usize,
    ) -> ScoreRow {
        ScoreRow {
            ah: ah.to_string(),
            algo: format!("algo-of-{ah}"),
            train: train.to_string(),
            eval: estimate.map(|_| "valid".to_string()),
            estimate,
            bca_lower: None,
            true_value: truth,
            ess: None,
            replicate: rep,
        }
    }

    #[test]
    fn pair_scores_keep_first_appearance_rrs_values_and_the_last_all_data_value() {
        let rows = vec![
            row("b", "rrs-1/train", Some(0.5), Some(0.25), 1),
            row("a", "rrs-1/valid", Some(1.0), None, 1),
            row("b", "cv2-1/train", Some(9.0), Some(9.0), 1),
            row("b", "all", None, Some(0.75), 1),
            row("a", "all", None, Some(2.0), 1),
            row("b", "rrs-1/train", None, Some(0.125), 2),
            row("b", "all", None, Some(0.875), 2),
            row("a", "all", None, None, 2),
        ];
        let p = PipelineInput {
            name: "demo".into(),
            domain: "chain".into(),
            trajectories: None,
            files: [(ScoreRow::FILE.to_string(), to_csv(&rows).unwrap())].into(),
            columns: Vec::new(),
        };
        let got = pair_scores(&p).unwrap();
        let want = |ah: &str, est: &[f64], truth: &[f64], all: Option<f64>| PairScores {
            ah: ah.to_string(),
            algo: format!("algo-of-{ah}"),
            rrs_estimates: est.to_vec(),
            rrs_true: truth.to_vec(),
            all_true: all,
        };
        assert_eq!(
            got,
            vec![
                want("b", &[0.5], &[0.25, 0.125], Some(0.875)),
                want("a", &[1.0], &[], None),
            ]
        );
    }

    #[test]
    fn a_pipeline_without_scores_is_an_error_naming_the_file() {
        let p = PipelineInput {
            name: "demo".into(),
            domain: "chain".into(),
            trajectories: None,
            files: BTreeMap::new(),
            columns: Vec::new(),
        };
        let e = pair_scores(&p).unwrap_err().to_string();
        assert!(e.contains("scores.csv"), "{e}");
    }
}
