//! The report task kind and its inputs.

use std::collections::BTreeMap;

use flow_engine::{Dep, Inputs, KeyReader, StageError, TaskContext, TaskKey, TaskKind};
use flow_results::{
    AhRow, DeployedRow, DrawRow, HeatRow, ReplicateRow, ResultFile, ScoreRow, selection_json,
    to_csv,
};

use super::ah::ah_rows;
use super::draws::draws_rows;
use super::heatmap::heatmap_rows;
use super::params::ReportParams;
use super::record::replicate_rows;
use super::replicate::{Replicate, method_draws};
use super::scores::scores_rows;
use super::selection::{deployed_rows, selection};
use super::spanning::add_spanning_files;
use crate::stage::artifact::{ReportFiles, RetrainResult, ScoresArtifact};

/// The files of `results/<name>/`: `scores.csv`, `selection.json`, `deployed.csv`,
/// `ah.csv`, `methods.csv`, `draws.csv`, `heatmap.csv`, `replicates.csv`, `paired.csv`
/// (with replicates) and `summary.md`; the last three and `methods.csv` are computed from
/// `replicates.csv` and `draws.csv` as written (`record.rs`). Built from artifacts only, so they are byte-identical for any `--jobs` or
/// machine. Every figure of `flow report` reads these files; none recomputes a selection.
///
/// Random streams: the draws of method `s` in replicate `r` come from ChaCha20 seeded by
/// `blake3(pool seed of r's score table, name of s)`, the heat map's RRS-K draws by
/// `blake3(pool seed, "heatmap rrs-K")`. The pool seed hashes the RRS splits' keys (the
/// score table's key when there is no RRS), so a method's figures do not move when other
/// selectors, and the evaluations they need, are added or reordered.
pub(crate) struct ReportStage;

/// Adds the CSV file of `rows`, named by their type.
fn put<T: ResultFile>(files: &mut BTreeMap<String, String>, rows: &[T]) -> Result<(), StageError> {
    let text = to_csv(rows).map_err(|e| StageError::wrap("writing csv", e))?;
    files.insert(T::FILE.into(), text);
    Ok(())
}

impl TaskKind for ReportStage {
    const NAME: &'static str = "report";
    const VERSION: &'static str = "6";
    type Params = ReportParams;
    type Inputs = ReportInputs;
    type Output = ReportFiles;

    /// Reads result files and writes tables: a cluster run computes it in its
    /// coordinating process.
    fn local(_: &ReportParams) -> bool {
        true
    }

    fn run(
        &self,
        p: ReportParams,
        inputs: ReportInputs,
        ctx: &TaskContext<'_>,
    ) -> Result<ReportFiles, StageError> {
        // A replicate at a time: its score table (megabytes decoded) is read, turned into
        // its rows of every file and dropped before the next one is read, so a report over
        // many replicates holds one table, not all (the rows of a replicate do not depend
        // on the others; each file's rows are in replicate order, as they always were).
        let mut rows = Rows::default();
        let mut first = None;
        for (r, inputs) in inputs.replicates.iter().enumerate() {
            let scores = ctx.get(&inputs.scores)?;
            let retrains: Vec<RetrainResult> = inputs
                .retrains
                .iter()
                .map(|d| ctx.get(d))
                .collect::<Result<_, _>>()?;
            // Without RRS there is no pool: the table's own key seeds the draws.
            let seed = scores.pool_seed.unwrap_or(inputs.scores.key().0);
            let oracle = scores.table.oracle_value();
            let methods = method_draws(&scores, &p.selectors, p.pool, p.draws, &seed);
            let rep = [(
                seed,
                Replicate {
                    scores,
                    retrains,
                    methods,
                    oracle,
                },
            )];
            if r == 0 {
                first = Some((selection(&p, &rep[0].1), ah_rows(&p, &rep[0].1)?));
            }
            // Its rows number it `first_replicate + r + 1`, as in a report of all.
            let pr = ReportParams {
                first_replicate: p.first_replicate + r as u32,
                ..p.clone()
            };
            let key = [inputs.scores.key().to_hex()];
            rows.scores.extend(scores_rows(&pr, &rep));
            rows.deployed.extend(deployed_rows(&pr, &rep));
            rows.draws.extend(draws_rows(&pr, &rep));
            rows.heat.extend(heatmap_rows(&pr, &rep));
            rows.replicates.extend(replicate_rows(&pr, &rep, &key));
        }
        let (selected, ah) = first.ok_or_else(|| StageError::msg("report: no replicate"))?;
        let mut files = BTreeMap::new();
        put::<ScoreRow>(&mut files, &rows.scores)?;
        files.insert(
            "selection.json".into(),
            selection_json(&selected).map_err(|e| StageError::wrap("selection.json", e))?,
        );
        put::<DeployedRow>(&mut files, &rows.deployed)?;
        put::<AhRow>(&mut files, &ah)?;
        put::<DrawRow>(&mut files, &rows.draws)?;
        put::<HeatRow>(&mut files, &rows.heat)?;
        put::<ReplicateRow>(&mut files, &rows.replicates)?;
        add_spanning_files(&p, &mut files).map_err(StageError::msg)?;
        Ok(ReportFiles { files })
    }
}

/// The rows of the per-replicate files, every replicate's in order.
#[derive(Default)]
struct Rows {
    scores: Vec<ScoreRow>,
    deployed: Vec<DeployedRow>,
    draws: Vec<DrawRow>,
    heat: Vec<HeatRow>,
    replicates: Vec<ReplicateRow>,
}

/// One replicate's part of the report: its score table and each selector's retrained
/// choice, in the pipeline's selector order.
#[derive(Debug, Clone)]
pub(crate) struct ReplicateInputs {
    /// The score table.
    pub scores: Dep<ScoresArtifact>,
    /// One per selector.
    pub retrains: Vec<Dep<RetrainResult>>,
}

/// What the report reads: every replicate's part, in order.
#[derive(Debug, Clone, Default)]
pub(crate) struct ReportInputs {
    /// One per replicate.
    pub replicates: Vec<ReplicateInputs>,
}

impl Inputs<ReportParams> for ReportInputs {
    fn keys(&self, out: &mut Vec<TaskKey>) {
        for r in &self.replicates {
            out.push(r.scores.key());
            out.extend(r.retrains.iter().map(|d| d.key()));
        }
    }
    fn read(p: &ReportParams, r: &mut KeyReader<'_>) -> Result<Self, String> {
        let replicates = (0..p.replicates)
            .map(|_| {
                Ok(ReplicateInputs {
                    scores: r.dep()?,
                    retrains: r.deps(p.selectors.len())?,
                })
            })
            .collect::<Result<_, String>>()?;
        Ok(ReportInputs { replicates })
    }
}
