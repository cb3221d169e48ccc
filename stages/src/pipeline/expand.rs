//! A checked pipeline becomes its task graph: every task built through its kind's typed
//! constructor, each reading the handles ([`Dep`]) the graph gave the tasks it reads.

use std::collections::BTreeMap;

use flow_engine::{Bytes, Dag, Dep, Task, TaskKey, TaskKind, TaskSpec, TaskTemplate};
use rayon::prelude::*;

use super::validate::{Ah, Pipeline, Source};
use crate::data::Dataset;
use crate::sim::Truth;
use crate::stage::bca::BcaStage;
use crate::stage::coverage::{Coverage, CoverageParams, CoverageStage};
use crate::stage::dataset::{DatasetInputs, DatasetParams, DatasetStage};
use crate::stage::evaluate::{EvaluateParams, EvaluateStage};
use crate::stage::file::{FileParams, FileStage};
use crate::stage::pretrain::PretrainStage;
use crate::stage::report::{ReplicateInputs, ReportInputs, ReportParams, ReportStage};
use crate::stage::retrain::{RetrainParams, RetrainStage};
use crate::stage::scores::{Entry, EntryInputs, Role, ScoresParams, ScoresStage};
use crate::stage::select::{SelectParams, SelectStage};
use crate::stage::split::{SplitParams, SplitStage};
use crate::stage::subset::{SubsetInputs, SubsetParams, SubsetStage};
use crate::stage::train::TrainStage;
use crate::stage::truth::TruthStage;
use crate::stage::{SplitArtifact, TrainTemplate, truth_of, truth_template};

/// The step between the all-data training seeds of two replicates of an imported dataset
/// ([`Pipeline::first_all_data_seed`]).
const REPLICATE_SEED_STRIDE: u32 = 1 << 16;

/// Bytes that enter the cache from outside (a CSV file): `flow run` records them as the
/// artifact of `spec` before executing, so no stage ever reads a path.
#[derive(Debug, Clone)]
pub struct ExternalInput {
    /// The `file` task.
    pub spec: TaskSpec,
    /// Its content.
    pub bytes: Vec<u8>,
}

/// A pipeline's task graph.
#[derive(Debug, Clone)]
pub struct Expanded {
    /// Every task.
    pub dag: Dag,
    /// Files to ingest before running.
    pub external: Vec<ExternalInput>,
    /// The report task, whose artifact holds the files of `results/<name>/`.
    pub report: TaskKey,
}

/// A named data subset in the graph: a tabular [`Dataset`] or continuous-control
/// episodes.
#[derive(Debug)]
pub(super) struct Subset<D = Dataset> {
    pub(super) data: Dep<D>,
    pub(super) label: String,
}

/// The imported CSV every replicate reads: its `file` task, file name and format.
struct CsvFile {
    file: Dep<Bytes>,
    name: String,
    format: crate::data::csv::Format,
}

/// `(train, valid)` of one split or fold.
pub(super) type Sides<D> = (Subset<D>, Subset<D>);

/// A replicate's training and evaluation subsets, and its RRS splits' coverage.
pub(super) struct Partitions<D = Dataset> {
    /// `(train, valid)` of each RRS split.
    pub(super) rrs: Vec<Sides<D>>,
    /// `(train, valid)` of each fold, per M.
    pub(super) folds: BTreeMap<usize, Vec<Sides<D>>>,
    /// Theorem 1's success of each RRS split (tabular data only).
    pub(super) coverage: Vec<Dep<Coverage>>,
}

/// A file read at load time (a dataset, a behaviour policy) as a `file` task, its bytes
/// recorded by `flow run` before anything executes, so no stage reads a path; its `file`
/// handle and its name.
pub(super) fn ingest(
    dag: &mut Dag,
    external: &mut Vec<ExternalInput>,
    path: &std::path::Path,
    bytes: &[u8],
) -> flow_engine::Result<(Dep<Bytes>, String)> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let task = FileStage::task(&FileParams::of(bytes), &(), format!("file {name}"))?;
    external.push(ExternalInput {
        spec: task.spec().clone(),
        bytes: bytes.to_vec(),
    });
    Ok((dag.add_task(task)?, name))
}

/// A command pair's script and dependency files, each a `file` task whose bytes `flow run`
/// records before anything executes (as [`ingest`] does for a dataset).
pub(super) fn ingest_user_files(
    dag: &mut Dag,
    external: &mut Vec<ExternalInput>,
    files: &[(crate::stage::FileRef, Vec<u8>)],
) -> flow_engine::Result<()> {
    for (f, bytes) in files {
        let task = crate::stage::file_task(f)?;
        external.push(ExternalInput {
            spec: task.spec().clone(),
            bytes: bytes.clone(),
        });
        dag.add_task(task)?;
    }
    Ok(())
}

/// The kinds that split a replicate's data, count each RRS split's coverage and take a
/// split's sides: the tabular ones, or the gymnasium ones (`expand_gym.rs`).
pub(super) trait SplitKinds {
    /// What a subset is.
    type Data;
    /// Adds the split task of `p`.
    fn split(
        &self,
        dag: &mut Dag,
        p: &SplitParams,
        label: String,
    ) -> flow_engine::Result<Dep<SplitArtifact>>;
    /// Adds the coverage task of an RRS split.
    fn coverage(
        &self,
        dag: &mut Dag,
        split: Dep<SplitArtifact>,
        label: String,
    ) -> flow_engine::Result<Dep<Coverage>>;
    /// Adds the task of one side of a split.
    fn side(
        &self,
        dag: &mut Dag,
        side: SubsetParams,
        split: Dep<SplitArtifact>,
        label: String,
    ) -> flow_engine::Result<Dep<Self::Data>>;
}

/// The tabular kinds on one dataset.
struct TabularKinds(Dep<Dataset>);

impl SplitKinds for TabularKinds {
    type Data = Dataset;
    fn split(
        &self,
        dag: &mut Dag,
        p: &SplitParams,
        label: String,
    ) -> flow_engine::Result<Dep<SplitArtifact>> {
        dag.add_task(SplitStage::task(p, &self.0, label)?)
    }
    fn coverage(
        &self,
        dag: &mut Dag,
        split: Dep<SplitArtifact>,
        label: String,
    ) -> flow_engine::Result<Dep<Coverage>> {
        dag.add_task(CoverageStage::task(
            &CoverageParams {},
            &(self.0, split),
            label,
        )?)
    }
    fn side(
        &self,
        dag: &mut Dag,
        side: SubsetParams,
        split: Dep<SplitArtifact>,
        label: String,
    ) -> flow_engine::Result<Dep<Dataset>> {
        let inputs = SubsetInputs {
            data: self.0,
            split: Some(split),
        };
        dag.add_task(SubsetStage::task(&side, &inputs, label)?)
    }
}

/// One training every AH pair needs: the subset it trains on, the one it is scored on
/// (none on all data), and what it is for in the score table.
pub(super) type Job<'a, D = Dataset> = (&'a Subset<D>, Option<&'a Subset<D>>, Role);

impl Pipeline {
    /// Expands the checked pipeline into its task graph. Pure: reads nothing, runs nothing.
    ///
    /// Per replicate: the dataset (replicate `r` of a simulator, or the one imported file),
    /// its RRS splits (each with its swap when the figure pool holds halves) and M-fold
    /// partitions, every AH pair trained on every subset with its evaluation, BCa bound
    /// and true value, `retrain.seeds` all-data trainings of every pair when true values
    /// exist, one score table, and a choice and retraining per selector. One report reads
    /// every replicate. Replicate 0's keys are those of a pipeline without replicates.
    /// [`Pipeline::waves`] is the same graph, one replicate at a time.
    pub fn expand(&self) -> flow_engine::Result<Expanded> {
        let (mut dag, external, inputs) =
            self.expand_replicates(Dag::new(), self.replicate_range())?;
        let report = dag.add_task(ReportStage::task(&self.report_params(), &inputs, "report")?)?;
        // The planner and the stages share their parameter types; this catches any task
        // built another way before it can reach the cache.
        crate::stage::registry().check_dag(&dag)?;
        Ok(Expanded {
            dag,
            external,
            report: report.key(),
        })
    }

    /// The tasks of replicates `reps` added to `dag` (empty, or a wave after others),
    /// without the report; the files to ingest; and the report's inputs from them.
    pub(super) fn expand_replicates(
        &self,
        mut dag: Dag,
        reps: std::ops::Range<u32>,
    ) -> flow_engine::Result<(Dag, Vec<ExternalInput>, ReportInputs)> {
        if let Source::Gym(g) = &self.source {
            return self.gym_replicates(dag, g, reps);
        }
        let mut external = Vec::new();

        // A CSV enters once; every replicate imports the same bytes (and trains its own
        // all-data policies: `first_all_data_seed`).
        let csv_file = match &self.source {
            Source::Csv {
                path,
                format,
                bytes,
            } => {
                let (file, name) = ingest(&mut dag, &mut external, path, bytes)?;
                Some(CsvFile {
                    file,
                    name,
                    format: *format,
                })
            }
            Source::Simulated { .. } | Source::Gym(_) => None,
        };

        // User files (a command pair's script and deps), ingested like a CSV.
        ingest_user_files(&mut dag, &mut external, &self.user_files)?;

        let mut inputs = ReportInputs::default();
        for r in reps {
            let rep = self.expand_replicate(&mut dag, r, csv_file.as_ref())?;
            inputs.replicates.push(rep);
        }
        Ok((dag, external, inputs))
    }

    /// The report's parameters: the selectors, the figure procedure's settings and the
    /// labels of the pairs whose label is not their id.
    pub(super) fn report_params(&self) -> ReportParams {
        ReportParams {
            selectors: self.selectors.clone(),
            truth: self.truth,
            estimator: self.ope,
            replicates: self.replicate_range().len() as u32,
            first_replicate: self.replicate_range().start,
            pool: self.pool,
            draws: self.draws,
            labels: self
                .ahs
                .iter()
                .filter(|a| a.label != a.id)
                .map(|a| (a.id.clone(), a.label.clone()))
                .collect(),
        }
    }

    /// The domain of a tabular pipeline (every pipeline but a gymnasium one, which
    /// `expand_replicates` sends to `gym_replicates` first).
    fn tabular_domain(&self) -> crate::data::DomainKind {
        self.domain()
            .expect("only a gymnasium pipeline has no domain, and it expands elsewhere")
    }

    /// One replicate's tasks; returns its part of the report: the score table and one
    /// retraining per selector.
    fn expand_replicate(
        &self,
        dag: &mut Dag,
        r: u32,
        csv_file: Option<&CsvFile>,
    ) -> flow_engine::Result<ReplicateInputs> {
        // Labels only; never part of a key.
        let prefix = if r == 0 {
            String::new()
        } else {
            format!("rep-{}/", r + 1)
        };
        let dataset = self.dataset_task(dag, r, &prefix, csv_file)?;
        let all = Subset {
            data: dag.add_task(SubsetStage::task(
                &SubsetParams::All,
                &SubsetInputs {
                    data: dataset,
                    split: None,
                },
                format!("subset {prefix}all"),
            )?)?,
            label: format!("{prefix}all"),
        };
        let parts = self.partitions(dag, r, &prefix, dataset)?;
        let jobs = self.jobs(&parts, &all);
        let first_seed = self.first_all_data_seed(r);
        let scores = self.score_table(dag, &prefix, &jobs, parts.coverage.clone(), first_seed)?;

        let mut retrains = Vec::with_capacity(self.selectors.len());
        for &selector in &self.selectors {
            let choice = dag.add_task(SelectStage::task(
                &SelectParams { selector },
                &scores,
                format!("{prefix}select {selector}"),
            )?)?;
            let p = RetrainParams {
                selector,
                truth: self.truth,
                domain: self.tabular_domain(),
                seeds: self.retrain_seeds,
                first_seed,
            };
            let label = format!("{prefix}retrain {selector} choice on all");
            retrains.push(dag.add_task(RetrainStage::task(&p, &(choice, all.data), label)?)?);
        }
        Ok(ReplicateInputs { scores, retrains })
    }

    /// The training seed of replicate `r`'s first all-data training (retrain seed `s` is
    /// trained with `first + s`). The replicates of a simulated dataset draw their own
    /// data, so their all-data trainings differ by their input already; those of an
    /// imported file (a CSV, gymnasium episodes) all read the same bytes, so replicate
    /// `r > 0` trains its own all-data networks from seeds `r * 2^16 + s`, each its own key
    /// and hence its own random stream. Replicate 0 keeps seeds `0..S`: the keys of a
    /// pipeline without replicates.
    pub(super) fn first_all_data_seed(&self, r: u32) -> u32 {
        const _: () = assert!(super::limits::MAX_RETRAIN_SEEDS < REPLICATE_SEED_STRIDE as usize);
        const _: () = assert!(
            (super::limits::MAX_REPLICATES as u64) * (REPLICATE_SEED_STRIDE as u64)
                <= u32::MAX as u64
        );
        let shared = match &self.source {
            Source::Csv { .. } => true,
            Source::Gym(g) => matches!(g.data, super::gym::GymData::Import { .. }),
            Source::Simulated { .. } => false,
        };
        if shared { r * REPLICATE_SEED_STRIDE } else { 0 }
    }

    /// Replicate `r`'s dataset: drawn from the simulator, or imported from the CSV.
    fn dataset_task(
        &self,
        dag: &mut Dag,
        r: u32,
        prefix: &str,
        csv_file: Option<&CsvFile>,
    ) -> flow_engine::Result<Dep<Dataset>> {
        let task = match (&self.source, csv_file) {
            (
                Source::Simulated {
                    domain,
                    trajectories,
                    policy,
                    epsilon,
                    optimal_episodes,
                },
                _,
            ) => {
                let p = DatasetParams::Simulate {
                    env: *domain,
                    trajectories: *trajectories,
                    policy: *policy,
                    epsilon: *epsilon,
                    seed: self.seed,
                    optimal_episodes: *optimal_episodes,
                    replicate: r,
                };
                let opt = optimal_episodes
                    .map(|k| format!(", {k} optimal"))
                    .unwrap_or_default();
                let label = format!(
                    "{prefix}simulate {domain} x{trajectories} ({policy}, epsilon {epsilon}{opt})"
                );
                DatasetStage::task(&p, &DatasetInputs::default(), label)?
            }
            (Source::Csv { .. }, Some(csv)) => DatasetStage::task(
                &DatasetParams::Import { format: csv.format },
                &DatasetInputs {
                    file: Some(csv.file),
                },
                format!("import {} ({})", csv.name, csv.format),
            )?,
            (Source::Csv { .. }, None) => unreachable!("a CSV source is ingested first"),
            (Source::Gym(_), _) => unreachable!("a gymnasium pipeline expands in gym_replicates"),
        };
        dag.add_task(task)
    }

    /// The RRS splits and M-fold partitions of a replicate's dataset, their sides as
    /// subsets, and each RRS split's coverage, through the tabular kinds.
    fn partitions(
        &self,
        dag: &mut Dag,
        r: u32,
        prefix: &str,
        dataset: Dep<Dataset>,
    ) -> flow_engine::Result<Partitions> {
        self.partitions_with(dag, r, prefix, &TabularKinds(dataset))
    }

    /// The RRS splits and M-fold partitions of a replicate's data, built by `kinds`: one
    /// layout and one set of labels for the tabular and the gymnasium kinds.
    pub(super) fn partitions_with<K: SplitKinds>(
        &self,
        dag: &mut Dag,
        r: u32,
        prefix: &str,
        kinds: &K,
    ) -> flow_engine::Result<Partitions<K::Data>> {
        let side = |dag: &mut Dag, side: SubsetParams, split, label: String| {
            let data = kinds.side(dag, side, split, format!("subset {label}"))?;
            Ok::<_, flow_engine::Error>(Subset { data, label })
        };
        let mut parts = Partitions {
            rrs: Vec::new(),
            folds: BTreeMap::new(),
            coverage: Vec::new(),
        };
        if let Some((repeats, valid_fraction)) = self.rrs {
            for k in 0..repeats {
                let p = SplitParams::Rrs {
                    index: k,
                    valid_fraction,
                    seed: self.seed,
                    replicate: r,
                };
                let name = format!("rrs-{}", k + 1);
                let split = kinds.split(dag, &p, format!("{prefix}split {name}"))?;
                parts.coverage.push(kinds.coverage(
                    dag,
                    split,
                    format!("{prefix}coverage of {name}"),
                )?);
                let tr = side(
                    dag,
                    SubsetParams::Train,
                    split,
                    format!("{prefix}{name}/train"),
                )?;
                let va = side(
                    dag,
                    SubsetParams::Valid,
                    split,
                    format!("{prefix}{name}/valid"),
                )?;
                parts.rrs.push((tr, va));
            }
        }
        for &m in &self.cv {
            let p = SplitParams::Cv {
                folds: m,
                seed: self.seed,
                replicate: r,
            };
            let split = kinds.split(dag, &p, format!("{prefix}split cv-{m}"))?;
            let mut v = Vec::new();
            for j in 0..m {
                let fold = format!("{prefix}cv{m}-{}", j + 1);
                let tr = side(
                    dag,
                    SubsetParams::Complement { fold: j },
                    split,
                    format!("{fold}/train"),
                )?;
                let va = side(
                    dag,
                    SubsetParams::Fold { fold: j },
                    split,
                    format!("{fold}/valid"),
                )?;
                v.push((tr, va));
            }
            parts.folds.insert(m, v);
        }
        Ok(parts)
    }

    /// Every (train subset, evaluation subset, role) an AH pair needs.
    pub(super) fn jobs<'a, D>(
        &self,
        parts: &'a Partitions<D>,
        all: &'a Subset<D>,
    ) -> Vec<Job<'a, D>> {
        let mut jobs: Vec<Job<'a, D>> = Vec::new();
        for (k, (tr, va)) in parts.rrs.iter().enumerate() {
            jobs.push((
                tr,
                Some(va),
                Role::Rrs {
                    split: k,
                    swap: false,
                },
            ));
            if self.needs_swaps() {
                jobs.push((
                    va,
                    Some(tr),
                    Role::Rrs {
                        split: k,
                        swap: true,
                    },
                ));
            }
        }
        for (m, v) in &parts.folds {
            for (j, (tr, va)) in v.iter().enumerate() {
                jobs.push((tr, Some(va), Role::Cv { folds: *m, fold: j }));
            }
        }
        // The figure procedure needs every pair's value on all data, listed oracle or not.
        if self.truth != Truth::None {
            for seed in 0..self.retrain_seeds as usize {
                jobs.push((all, None, Role::All { seed }));
            }
        }
        jobs
    }

    /// Every pair's tasks for every job, and the score table over them.
    fn score_table(
        &self,
        dag: &mut Dag,
        prefix: &str,
        jobs: &[Job<'_>],
        coverage: Vec<Dep<Coverage>>,
        first_seed: u32,
    ) -> flow_engine::Result<Dep<crate::stage::ScoresArtifact>> {
        // BCa bounds on every RRS score, so `bca` is drawn from the same pool.
        let bca = self.selectors.iter().any(|s| s.needs_bca());
        let shared = Shared {
            evaluate: EvaluateStage::template(&EvaluateParams {
                estimator: self.ope,
            })?,
            bca: bca.then(|| BcaStage::template(&self.bca)).transpose()?,
            truth: match self.truth {
                Truth::None => None,
                truth => Some(truth_template(truth, self.tabular_domain())?),
            },
            first_seed,
        };
        // Every pair's tasks are built on all threads (their keys and labels are most of an
        // expansion), then added in the order a serial loop would add them, so the graph
        // and the score table's layout do not depend on the threads. Collected in order
        // first, so that of several failing pairs the first one's error is reported.
        let built: Vec<flow_engine::Result<Vec<PairTasks>>> = self
            .ahs
            .par_iter()
            .map(|ah| self.pair_tasks(ah, jobs, &shared))
            .collect();
        let built = built.into_iter().collect::<flow_engine::Result<Vec<_>>>()?;
        let mut trainings = Vec::with_capacity(built.iter().map(Vec::len).sum());
        let split0 = Role::Rrs {
            split: 0,
            swap: false,
        };
        let mut bvft_pairs = Vec::new();
        for t in built.into_iter().flatten() {
            if let Some(fit) = t.pretrain {
                dag.add_task(fit)?;
            }
            if t.entry.role == split0 {
                let label = t.train.spec().ah.clone().unwrap_or_default();
                bvft_pairs.push((t.entry.ah.clone(), label, t.train.dep()));
            }
            dag.add_task(t.train)?;
            let inputs = EntryInputs {
                score: t.evaluate.map(|e| dag.add_task(e)).transpose()?,
                bca: t.bca.map(|b| dag.add_task(b)).transpose()?,
                truth: t.truth.map(|v| dag.add_task(v)).transpose()?,
            };
            trainings.push((t.entry, inputs));
        }
        let configs = self
            .ahs
            .iter()
            .map(|a| (a.id.clone(), a.train_params()))
            .collect();
        let (mut params, mut inputs) = ScoresParams::new(trainings, coverage, self.ope, configs);
        let strategies = super::expand_bvft::strategies(&self.selectors);
        if let Some((_, Some(va), _)) = jobs.iter().find(|j| j.2 == split0) {
            let bvft = super::expand_bvft::tasks(
                dag,
                prefix,
                &strategies,
                &bvft_pairs,
                va.data,
                &va.label,
            )?;
            params.add_bvft(&mut inputs, bvft);
        }
        let label = format!("{prefix}scores ({} AH pairs)", self.ahs.len());
        dag.add_task(ScoresStage::task(&params, &inputs, label)?)
    }

    /// One AH pair's tasks for every (train subset, evaluation subset, role), with its
    /// score table entries (their input positions are filled in by [`ScoresParams::new`]).
    fn pair_tasks(
        &self,
        ah: &Ah,
        jobs: &[Job<'_>],
        shared: &Shared,
    ) -> flow_engine::Result<Vec<PairTasks>> {
        let base = ah.train_params();
        // Tasks are named by the pair's label (what the file writes). The seed is the
        // training's, not the algorithm's: one label for all. Each all-data seed is one
        // job, so only the split trainings share a template.
        let trained = TrainTemplate::new(&base, &ah.label)?;
        let mut out = Vec::with_capacity(jobs.len());
        for &(tr, va, role) in jobs {
            let tasks = match role {
                Role::All { seed } => {
                    TrainTemplate::new(&base.with_seed(shared.first_seed + seed as u32), &ah.label)?
                        .tasks(tr.data, &tr.label)
                }
                _ => trained.tasks(tr.data, &tr.label),
            };
            let train = tasks.train;
            let truth = shared.truth.as_ref().map(|t| truth_of(t, &train));
            let train_label = match role {
                Role::All { seed } if seed > 0 => format!("{} (seed {seed})", tr.label),
                _ => tr.label.clone(),
            };
            let mut entry = Entry {
                ah: ah.id.clone(),
                algo: ah.config.name().to_string(),
                train: train_label,
                role,
                eval: None,
                score_input: None,
                bca_input: None,
                truth_input: None,
            };
            let (mut evaluate, mut bound) = (None, None);
            if let Some(va) = va {
                let label = format!("evaluate {} on {} ({})", ah.label, va.label, self.ope);
                let ev = shared
                    .evaluate
                    .task(&(train.dep(), va.data), label)
                    .with_ah(&ah.label);
                entry.eval = Some(va.label.clone());
                if let Some(b) = &shared.bca
                    && matches!(role, Role::Rrs { .. })
                {
                    let label = format!("bca {} on {}", ah.label, va.label);
                    bound = Some(b.task(&ev.dep(), label).with_ah(&ah.label));
                }
                evaluate = Some(ev);
            }
            out.push(PairTasks {
                pretrain: tasks.pretrain,
                train,
                evaluate,
                bca: bound,
                truth,
                entry,
            });
        }
        Ok(out)
    }
}

/// The parameters every pair's evaluations, BCa bounds and true values share, each
/// serialised once for the whole pipeline.
struct Shared {
    evaluate: TaskTemplate<EvaluateStage>,
    bca: Option<TaskTemplate<BcaStage>>,
    truth: Option<TaskTemplate<TruthStage>>,
    /// The replicate's first all-data training seed ([`Pipeline::first_all_data_seed`]).
    first_seed: u32,
}

/// The tasks one AH pair needs for one (train subset, evaluation subset, role), in the
/// order they are added to the graph.
struct PairTasks {
    pretrain: Option<Task<PretrainStage>>,
    train: Task<TrainStage>,
    evaluate: Option<Task<EvaluateStage>>,
    bca: Option<Task<BcaStage>>,
    truth: Option<Task<TruthStage>>,
    entry: Entry,
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::algo::AlgoConfig;

    fn pipeline(selectors: &str, extra_ah: &str) -> Pipeline {
        pipeline_with(selectors, extra_ah, "")
    }

    /// `extra` is appended to the file (top-level keys).
    fn pipeline_with(selectors: &str, extra_ah: &str, extra: &str) -> Pipeline {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            format!(
                "name: t\nseed: 1\ndataset: {{env: sepsis-pomdp, trajectories: 50}}\nsplits:\n  rrs: {{repeats: 3}}\n  cv: [5]\n\
                 algorithms:\n  - algo: bc\n    grid: {{epochs: [1, 2]}}\n  - algo: pmdp\n{extra_ah}ope: wis\nselectors: [{selectors}]\n{extra}"
            ),
        )
        .unwrap();
        super::super::load(&p).unwrap()
    }

    fn count(e: &Expanded, stage: &str) -> usize {
        e.dag.tasks().filter(|t| t.stage() == stage).count()
    }

    #[test]
    fn train_tasks_are_shared_across_selectors() {
        let e = pipeline(
            "one-split, bca, cv-2, cv-5, nested-cv-3, rrs-2, rrs-3, oracle",
            "",
        )
        .expand()
        .unwrap();
        let h = 3;
        let k = 3;
        assert_eq!(count(&e, "train"), h * (2 * k + 5 + 1));
        // BCa on every half of the figure pool, so `bca` is drawn like `one-split`.
        assert_eq!(count(&e, "bca"), h * 2 * k);
        assert_eq!(count(&e, "select"), 8);
        assert_eq!(count(&e, "coverage"), k);
    }

    fn keys(e: &Expanded, stage: &str) -> std::collections::BTreeSet<TaskKey> {
        e.dag
            .tasks()
            .filter(|t| t.stage() == stage)
            .map(|t| t.key())
            .collect()
    }

    #[test]
    fn the_figure_pool_does_not_depend_on_the_selectors() {
        // Swaps and all-data trainings exist whether or not cv-2/nested-cv/oracle are listed.
        let few = pipeline("one-split, rrs-2", "").expand().unwrap();
        let many = pipeline("one-split, cv-2, nested-cv-3, rrs-2, oracle", "")
            .expand()
            .unwrap();
        assert_eq!(keys(&few, "train"), keys(&many, "train"));
        assert_eq!(keys(&few, "evaluate"), keys(&many, "evaluate"));
        assert_eq!(keys(&few, "scores"), keys(&many, "scores"));
        // The pool of splits only: no swaps unless a selector reads them.
        assert_eq!(count(&few, "train"), 3 * (2 * 3 + 5 + 1));
        let mut p = pipeline("one-split, rrs-2", "");
        p.pool = crate::select::SplitPool::Splits;
        let only = p.expand().unwrap();
        assert_eq!(count(&only, "train"), 3 * (3 + 5 + 1));
    }

    #[test]
    fn retrain_seeds_add_all_data_trainings_shared_with_the_oracle() {
        let one = pipeline("rrs-3, oracle", "").expand().unwrap();
        let three = pipeline_with("rrs-3, oracle", "", "retrain: {seeds: 3}")
            .expand()
            .unwrap();
        let (a, b) = (keys(&one, "train"), keys(&three, "train"));
        assert!(a.is_subset(&b), "seed 0 keeps its keys");
        assert_eq!(
            b.len() - a.len(),
            3 * 2,
            "two more all-data trainings per pair"
        );
        let extra: Vec<_> = three
            .dag
            .tasks()
            .filter(|t| t.stage() == "train" && !a.contains(&t.key()))
            .collect();
        assert!(
            extra.iter().all(|t| t.label.ends_with(" on all")),
            "{:?}",
            extra[0].label
        );
        let seeds: std::collections::BTreeSet<u64> = extra
            .iter()
            .map(|t| t.fingerprint.params["seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds.into_iter().collect::<Vec<_>>(), [1, 2]);
        let r = three.dag.tasks().find(|t| t.stage() == "retrain").unwrap();
        assert_eq!(r.fingerprint.params["seeds"], 3);
    }

    #[test]
    fn pairs_that_differ_only_after_the_fit_share_one_pretrain_task() {
        // bc, bc_pois and bc_mini_pois of equal widths, epochs and safety start from one BC
        // fit; bcq and mbsqi of equal widths and epochs from one G, whatever `ess_penalty`,
        // `threshold` and `beta` say. Another safety or width is another fit.
        let ahs = "  - algo: bc_pois\n    grid: {epochs: [1, 2], ess_penalty: [0, 0.05]}\n\
                   \x20 - algo: bc_mini_pois\n    grid: {epochs: [2], safety: [0.01, 0.05]}\n\
                   \x20 - algo: bcq\n    grid: {threshold: [0.1, 0.5]}\n\
                   \x20 - algo: mbsqi\n    grid: {beta: [1, 4], hidden: [64, 32]}\n";
        let e = pipeline_with("rrs-3, oracle", ahs, "retrain: {seeds: 2}")
            .expand()
            .unwrap();
        // Training subsets: 3 splits x 2 halves (swaps), 5 folds, 2 all-data seeds.
        let subsets = 3 * 2 + 5 + 2;
        // BC fits: epochs 1 and 2 at safety 0.01, epochs 2 at 0.05. G fits: widths 64, 32.
        assert_eq!(count(&e, "pretrain"), subsets * (3 + 2));
        let fit_of = |t: &TaskSpec| {
            let k = t.fingerprint.inputs[1];
            let fit = e.dag.tasks().find(|f| f.key() == k).unwrap();
            assert_eq!(fit.stage(), "pretrain", "{}", t.label);
            assert_eq!(fit.fingerprint.inputs, [t.fingerprint.inputs[0]]);
            k
        };
        // The fits of the pairs whose id is `id`, or starts with `id` when it ends in `*`.
        let on = |id: &str| {
            let trains: Vec<_> = e
                .dag
                .tasks()
                .filter(|t| t.stage() == "train")
                .filter_map(|t| Some((t, t.label.strip_suffix(" on rrs-1/train")?)))
                .filter(|(_, l)| match id.strip_suffix('*') {
                    Some(prefix) => l.starts_with(&format!("train {prefix}")),
                    None => *l == format!("train {id}"),
                })
                .map(|(t, _)| t)
                .collect();
            assert!(!trains.is_empty(), "{id}");
            trains
                .into_iter()
                .map(fit_of)
                .collect::<std::collections::BTreeSet<_>>()
        };
        let bc_e2 = on("bc{epochs=2}");
        assert_eq!(bc_e2.len(), 1);
        assert_eq!(on("bc_pois{epochs=2*"), bc_e2, "both ess_penalty values");
        // Labelled as written: safety 0.01 is the default, and shares BC's fit.
        assert_eq!(
            on("bc_mini_pois{epochs=2,safety=0.01}"),
            bc_e2,
            "safety 0.01 is the default"
        );
        assert_eq!(on("bc_mini_pois{epochs=2,safety=0.05}").len(), 1);
        assert!(on("bc_mini_pois{epochs=2,safety=0.05}").is_disjoint(&bc_e2));
        assert_eq!(on("bc{epochs=1}"), on("bc_pois{epochs=1*"));
        let g = on("bcq*");
        assert_eq!(g.len(), 1, "both thresholds");
        assert_eq!(on("mbsqi{beta=1,*"), on("mbsqi{beta=4,*"));
        assert_eq!(on("mbsqi{beta=1,*").len(), 2, "two widths");
        assert_eq!(on("mbsqi{beta=1,hidden=64}"), g, "bcq and mbsqi at [64,64]");
        // Other subsets and the retrain seeds have fits of their own; pois and pmdp none.
        let all: Vec<_> = e
            .dag
            .tasks()
            .filter(|t| t.stage() == "train" && t.label == "train bcq{threshold=0.1} on all")
            .collect();
        assert_eq!(all.len(), 2);
        assert_ne!(fit_of(all[0]), fit_of(all[1]));
        assert!(!g.contains(&fit_of(all[0])));
        for t in e.dag.tasks().filter(|t| t.label.starts_with("train pmdp")) {
            assert_eq!(t.fingerprint.inputs.len(), 1);
        }
    }

    #[test]
    fn replicates_resimulate_and_share_equal_keys() {
        let one = pipeline("rrs-3, oracle", "").expand().unwrap();
        let three = pipeline_with("rrs-3, oracle", "", "replicates: 3")
            .expand()
            .unwrap();
        assert_eq!(count(&three, "dataset"), 3);
        assert_eq!(count(&three, "scores"), 3);
        assert_eq!(count(&three, "train"), 3 * count(&one, "train"));
        // Replicate 0 is the pipeline without replicates.
        assert!(keys(&one, "train").is_subset(&keys(&three, "train")));
        assert_eq!(count(&three, "report"), 1);
        let report = three.dag.get(&three.report).unwrap();
        assert_eq!(report.fingerprint.inputs.len(), 3 * (1 + 2));
    }

    /// A pipeline on an imported CSV (40 simulated Sepsis-POMDP trajectories), with
    /// `extra` appended; its folder is kept alive by the returned guard.
    pub(in crate::pipeline) fn csv_pipeline(extra: &str) -> (Pipeline, tempfile::TempDir) {
        let dir = tempfile::tempdir().unwrap();
        let data = crate::sim::sample(
            crate::data::DomainKind::SepsisPomdp,
            crate::sim::NamedPolicy::Behavior,
            0.05,
            40,
            5,
        )
        .unwrap();
        let csv = dir.path().join("data.csv");
        crate::data::csv::write(&csv, &data, crate::data::csv::Format::SsrSepsis).unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            format!(
                "name: c\nseed: 1\ndataset: {{csv: data.csv, format: ssr-sepsis}}\ntruth: exact\n\
                 splits:\n  rrs: {{repeats: 2}}\nalgorithms:\n  - algo: bc\n    grid: {{epochs: [1]}}\n\
                 \x20 - algo: pmdp\nope: wis\nselectors: [rrs-2, oracle]\nfigure: {{draws: 10}}\n{extra}"
            ),
        )
        .unwrap();
        (super::super::load(&p).unwrap(), dir)
    }

    /// The all-data trainings of each replicate, by replicate prefix (`""`, `"rep-2/"`..).
    fn all_data_trains(e: &Expanded) -> BTreeMap<String, std::collections::BTreeSet<TaskKey>> {
        let mut out: BTreeMap<String, std::collections::BTreeSet<TaskKey>> = BTreeMap::new();
        for t in e.dag.tasks().filter(|t| t.stage() == "train") {
            let Some((_, on)) = t.label.split_once(" on ") else {
                continue;
            };
            let on = on.split(" (seed").next().unwrap();
            if let Some(prefix) = on.strip_suffix("all") {
                out.entry(prefix.to_string()).or_default().insert(t.key());
            }
        }
        out
    }

    /// Issue 24: every replicate of a CSV imports the same bytes, so its all-data
    /// trainings had one key for all replicates (one true-value table, no retrain noise
    /// between replicates). Replicate r > 0 now trains its own, with seeds of its own;
    /// replicate 0 keeps the keys of a pipeline without replicates.
    #[test]
    fn csv_replicates_train_their_own_all_data_policies() {
        let (one, _d1) = csv_pipeline("retrain: {seeds: 2}\n");
        let (three, _d3) = csv_pipeline("retrain: {seeds: 2}\nreplicates: 3\n");
        let (one, three) = (one.expand().unwrap(), three.expand().unwrap());
        assert_eq!(count(&three, "dataset"), 1, "one import of the same bytes");
        let by_rep = all_data_trains(&three);
        assert_eq!(by_rep.len(), 3, "{:?}", by_rep.keys());
        for trains in by_rep.values() {
            assert_eq!(trains.len(), 2 * 2, "two pairs x two retrain seeds");
        }
        let reps: Vec<_> = by_rep.values().collect();
        for i in 0..3 {
            for j in i + 1..3 {
                assert!(reps[i].is_disjoint(reps[j]), "replicates {i} and {j}");
            }
        }
        // Replicate 0 is the pipeline without replicates, key for key.
        assert!(keys(&one, "train").is_subset(&keys(&three, "train")));
        assert_eq!(all_data_trains(&one)[""], by_rep[""]);
        let one_all: std::collections::BTreeSet<TaskKey> =
            one.dag.tasks().map(|t| t.key()).collect();
        let three_all: std::collections::BTreeSet<TaskKey> =
            three.dag.tasks().map(|t| t.key()).collect();
        let report = |e: &Expanded| e.dag.get(&e.report).unwrap().key();
        assert!(
            one_all
                .iter()
                .filter(|k| **k != report(&one))
                .all(|k| three_all.contains(k))
        );
        // The retraining of a choice uses its replicate's seeds; replicate 0's has none
        // in its key.
        let first: Vec<Option<u64>> = three
            .dag
            .tasks()
            .filter(|t| t.stage() == "retrain")
            .map(|t| {
                t.fingerprint
                    .params
                    .get("first_seed")
                    .and_then(|v| v.as_u64())
            })
            .collect();
        assert_eq!(
            first,
            [
                None,
                None,
                Some(1 << 16),
                Some(1 << 16),
                Some(2 << 16),
                Some(2 << 16)
            ]
        );
        // Simulated replicates draw their own data: their seeds are left as they were.
        let sim = pipeline_with("rrs-3, oracle", "", "replicates: 2")
            .expand()
            .unwrap();
        assert!(
            sim.dag.tasks().filter(|t| t.stage() == "retrain").all(|t| t
                .fingerprint
                .params
                .get("first_seed")
                .is_none())
        );
    }

    /// The same, run: the two replicates of a CSV train different BC policies on all
    /// data, so their true-value tables differ, and each replicate's retraining of its
    /// choice is one of its own all-data trainings.
    #[test]
    fn csv_replicates_have_their_own_true_values() {
        let (p, _dir) = csv_pipeline("replicates: 2\n");
        let e = p.expand().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let runner = crate::testutil::run_expanded(&e, dir.path(), 2);
        let tables: Vec<crate::stage::ScoresArtifact> = e
            .dag
            .tasks()
            .filter(|t| t.stage() == "scores")
            .map(|t| {
                let bytes = runner.cached_artifact(&t.key(), &t.label).unwrap().unwrap();
                serde_json::from_slice(&bytes).unwrap()
            })
            .collect();
        assert_eq!(tables.len(), 2);
        let value = |t: &crate::stage::ScoresArtifact, id: &str| {
            t.table
                .rows
                .iter()
                .find(|r| r.id.0 == id)
                .unwrap()
                .true_value
        };
        let bc = "bc{epochs=1}";
        for id in [bc, "pmdp"] {
            assert_ne!(
                value(&tables[0], id),
                value(&tables[1], id),
                "{id}: its own training"
            );
        }
    }

    #[test]
    fn adding_an_ah_keeps_every_old_train_key() {
        let a = pipeline("rrs-3, oracle", "").expand().unwrap();
        let b = pipeline("rrs-3, oracle", "  - algo: bcq\n")
            .expand()
            .unwrap();
        let old: std::collections::HashSet<_> = a
            .dag
            .tasks()
            .filter(|t| t.stage() == "train")
            .map(|t| t.key())
            .collect();
        let new: std::collections::HashSet<_> = b
            .dag
            .tasks()
            .filter(|t| t.stage() == "train")
            .map(|t| t.key())
            .collect();
        assert!(old.is_subset(&new));
        assert_eq!(
            new.len() - old.len(),
            2 * 3 + 5 + 1,
            "3 rrs splits and swaps + 5 folds + all"
        );
    }

    /// The graph an older binary planned: `edit` applied to every fingerprint, keys
    /// recomputed downstream.
    fn as_planned_by(dag: &Dag, edit: impl Fn(&mut flow_engine::Fingerprint)) -> Dag {
        let mut keys = std::collections::HashMap::new();
        let mut out = Dag::new();
        for t in dag.tasks() {
            let mut f = t.fingerprint.clone();
            edit(&mut f);
            f.inputs = f.inputs.iter().map(|k| keys[k]).collect();
            let mut old = TaskSpec::new(f, t.label.clone());
            old.ah = t.ah.clone();
            keys.insert(t.key(), out.add(old).unwrap());
        }
        out
    }

    #[test]
    fn a_version_bump_of_one_algorithm_reruns_only_its_pairs_and_says_why() {
        let now = pipeline("rrs-3, oracle", "").expand().unwrap();
        let before = as_planned_by(&now.dag, |f| {
            if f.stage == "train" && f.version.contains("+bc.") {
                f.version = f.version.replace("+bc.3", "+bc.2");
            }
        });
        let done: std::collections::HashSet<TaskKey> = before.tasks().map(|t| t.key()).collect();
        let plan = flow_engine::Plan::with_done(&now.dag, &done);
        let pending_trains: Vec<_> = plan
            .tasks
            .iter()
            .filter(|t| t.stage == "train" && t.status == flow_engine::TaskStatus::Pending)
            .collect();
        assert_eq!(
            pending_trains.len(),
            2 * (2 * 3 + 5 + 1),
            "the two bc pairs, every subset"
        );
        assert!(
            pending_trains
                .iter()
                .all(|t| t.ah.unwrap().starts_with("bc{"))
        );
        assert!(
            plan.tasks
                .iter()
                .filter(|t| t.ah == Some("pmdp"))
                .all(|t| t.status == flow_engine::TaskStatus::Cached)
        );

        let computed = before.tasks().map(|t| (t.key(), 1.0)).collect();
        let history = flow_engine::why::History::new(before.tasks().cloned().collect(), computed);
        for t in &pending_trains {
            let r = history.explain(now.dag.get(&t.key).unwrap(), &now.dag);
            assert_eq!(
                r.versions(),
                vec![("1+bc.2".to_string(), "1+bc.3".to_string())],
                "{}",
                t.label
            );
            assert!(r.param_paths().is_empty());
        }
    }

    #[test]
    fn train_versions_name_only_their_own_algorithm() {
        for name in crate::algo::ALGORITHMS.iter().filter(|n| **n != "command") {
            let cfg = AlgoConfig::from_params(name, &Default::default()).unwrap();
            let p = crate::stage::TrainParams {
                algo: cfg.clone(),
                files: Vec::new(),
                seed: 0,
            };
            let v = <crate::stage::train::TrainStage as TaskKind>::version(&p);
            assert_eq!(v, format!("1+{name}.{}", cfg.version()));
        }
    }

    #[test]
    fn a_task_whose_params_do_not_fit_its_kind_is_refused_at_plan_time() {
        let e = pipeline("rrs-3, oracle", "").expand().unwrap();
        let registry = crate::stage::registry();
        registry.check_dag(&e.dag).unwrap();
        let ev = e.dag.tasks().find(|t| t.stage() == "evaluate").unwrap();
        // A planner that spelled a field differently from the stage.
        let mut f = ev.fingerprint.clone();
        f.params = serde_json::json!({"estimatr": "wis"}).into();
        let err = registry
            .check(&TaskSpec::new(f, "bad"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("estimatr") && err.contains("evaluate"),
            "{err}"
        );
        // One built for an older implementation.
        let mut f = ev.fingerprint.clone();
        f.version = "0".into();
        let err = registry
            .check(&TaskSpec::new(f, "old"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("version 0"), "{err}");
    }

    #[test]
    fn ah_ids_list_non_default_params() {
        let m: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(r#"{"epochs": 15, "hidden": [32, 32]}"#).unwrap();
        let cfg = AlgoConfig::from_params("bc", &m).unwrap();
        assert_eq!(cfg.id(), "bc{epochs=15,hidden=[32,32]}");
        assert_eq!(
            AlgoConfig::from_params("bcq", &Default::default())
                .unwrap()
                .id(),
            "bcq"
        );
    }
}
