//! The task graph of a pipeline on a gymnasium dataset: the same layout as a tabular
//! pipeline's (RRS splits with their swaps, M-fold partitions, every AH pair trained on
//! every subset and scored on its other side, all-data trainings for the true values, one
//! score table, a choice and a retraining per selector, one report), built from the
//! continuous-control kinds of `stage::gym`. The score table, the selectors, the BCa
//! bounds and the report are the tabular ones.

use flow_engine::{Bytes, Dag, Dep, TaskKind};

use super::expand::{Expanded, Job, SplitKinds, Subset, ingest};
use super::gym::{GymData, GymSource};
use super::validate::Pipeline;
use crate::data::Episodes;
use crate::sim::Truth;
use crate::stage::SplitArtifact;
use crate::stage::bca::BcaStage;
use crate::stage::coverage::{Coverage, CoverageParams};
use crate::stage::gym::coverage::GymCoverageStage;
use crate::stage::gym::data::{GymBehavior, GymDataInputs, GymDataParams, GymDataStage};
use crate::stage::gym::fqe::{GymFqeParams, GymFqeStage};
use crate::stage::gym::retrain::{GymRetrainParams, GymRetrainStage};
use crate::stage::gym::split::GymSplitStage;
use crate::stage::gym::subset::GymSubsetStage;
use crate::stage::gym::train::gym_train_task;
use crate::stage::gym::truth::{GymTruthParams, GymTruthStage};
use crate::stage::report::{ReplicateInputs, ReportInputs, ReportStage};
use crate::stage::scores::{Entry, EntryInputs, Role, ScoresParams, ScoresStage};
use crate::stage::select::{SelectParams, SelectStage};
use crate::stage::split::SplitParams;
use crate::stage::subset::SubsetParams;

/// The label prefix of replicate `r`'s tasks (none for replicate 0). Labels only; never part
/// of a key.
fn rep_prefix(r: u32) -> String {
    if r == 0 {
        String::new()
    } else {
        format!("rep-{}/", r + 1)
    }
}

/// The gymnasium kinds on one dataset's episodes.
struct GymKinds(Dep<Episodes>);

impl SplitKinds for GymKinds {
    type Data = Episodes;
    fn split(
        &self,
        dag: &mut Dag,
        p: &SplitParams,
        label: String,
    ) -> flow_engine::Result<Dep<SplitArtifact>> {
        dag.add_task(GymSplitStage::task(p, &self.0, label)?)
    }
    fn coverage(
        &self,
        dag: &mut Dag,
        split: Dep<SplitArtifact>,
        label: String,
    ) -> flow_engine::Result<Dep<Coverage>> {
        dag.add_task(GymCoverageStage::task(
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
    ) -> flow_engine::Result<Dep<Episodes>> {
        dag.add_task(GymSubsetStage::task(&side, &(self.0, split), label)?)
    }
}

impl Pipeline {
    /// The graph of a gymnasium pipeline. Pure: reads nothing, runs nothing.
    pub(super) fn expand_gym(&self, g: &GymSource) -> flow_engine::Result<Expanded> {
        let mut dag = Dag::new();
        let mut external = Vec::new();
        // The file every replicate reads: the user's data, or the behaviour policy.
        let file: Option<Dep<Bytes>> = match &g.data {
            GymData::Import { path, bytes, .. }
            | GymData::Generate {
                policy: Some((path, bytes)),
                ..
            } => Some(ingest(&mut dag, &mut external, path, bytes)?.0),
            GymData::Generate { policy: None, .. } => None,
        };
        // User files (a command pair's script and deps), ingested like the data file.
        super::expand::ingest_user_files(&mut dag, &mut external, &self.user_files)?;
        let truth = match self.truth {
            Truth::Rollouts(n) => Some(GymTruthParams {
                env: g.env.clone(),
                episodes: n,
                max_steps: g.max_steps,
                // One set of start states for every policy of the pipeline.
                seed: self.seed as u32,
                library: g.library.clone(),
            }),
            _ => None,
        };
        let mut inputs = ReportInputs::default();
        for r in 0..self.replicates {
            let rep = self.gym_replicate(&mut dag, g, r, file, truth.as_ref())?;
            inputs.replicates.push(rep);
        }
        let p = self.report_params();
        let report = dag.add_task(ReportStage::task(&p, &inputs, "report")?)?;
        crate::stage::registry().check_dag(&dag)?;
        Ok(Expanded {
            dag,
            external,
            report: report.key(),
        })
    }

    /// One replicate: its dataset, partitions, trainings, score table and retrainings.
    fn gym_replicate(
        &self,
        dag: &mut Dag,
        g: &GymSource,
        r: u32,
        file: Option<Dep<Bytes>>,
        truth: Option<&GymTruthParams>,
    ) -> flow_engine::Result<ReplicateInputs> {
        let prefix = rep_prefix(r);
        let (params, label) = match &g.data {
            GymData::Generate { episodes, policy } => (
                GymDataParams::Generate {
                    env: g.env.clone(),
                    behavior: match policy {
                        None => GymBehavior::Random,
                        Some(_) => GymBehavior::Policy,
                    },
                    episodes: *episodes,
                    max_steps: g.max_steps,
                    seed: self.seed,
                    replicate: r,
                    library: g.library.clone(),
                },
                format!("{prefix}generate {} x{episodes}", g.env),
            ),
            GymData::Import { format, path, .. } => (
                GymDataParams::Import {
                    format: *format,
                    env: g.env.clone(),
                    library: g.library.clone(),
                },
                format!(
                    "import {} ({format})",
                    path.file_name().unwrap_or_default().to_string_lossy()
                ),
            ),
        };
        let dataset = dag.add_task(GymDataStage::task(&params, &GymDataInputs { file }, label)?)?;
        let all = Subset {
            data: dataset,
            label: format!("{prefix}all"),
        };
        let parts = self.partitions_with(dag, r, &prefix, &GymKinds(dataset))?;
        let jobs = self.jobs(&parts, &all);
        let scores = self.gym_score_table(dag, g, r, &jobs, parts.coverage.clone(), truth)?;
        let mut retrains = Vec::with_capacity(self.selectors.len());
        for &selector in &self.selectors {
            let choice = dag.add_task(SelectStage::task(
                &SelectParams { selector },
                &scores,
                format!("{prefix}select {selector}"),
            )?)?;
            let p = GymRetrainParams {
                selector,
                seeds: self.retrain_seeds,
                library: g.library.clone(),
                threads: g.threads,
                truth: truth.cloned(),
                first_seed: self.first_all_data_seed(r),
            };
            let label = format!("{prefix}retrain {selector} choice on all");
            retrains.push(dag.add_task(GymRetrainStage::task(&p, &(choice, dataset), label)?)?);
        }
        Ok(ReplicateInputs { scores, retrains })
    }

    /// Every pair trained for every job, scored by FQE on the job's other side (with its
    /// BCa bound on RRS halves), valued by rollouts on all data; the score table over them.
    fn gym_score_table(
        &self,
        dag: &mut Dag,
        g: &GymSource,
        r: u32,
        jobs: &[Job<'_, Episodes>],
        coverage: Vec<Dep<Coverage>>,
        truth: Option<&GymTruthParams>,
    ) -> flow_engine::Result<Dep<crate::stage::ScoresArtifact>> {
        let prefix = rep_prefix(r);
        let first_seed = self.first_all_data_seed(r);
        let bca = self.selectors.iter().any(|s| s.needs_bca());
        let fqe = GymFqeStage::template(&GymFqeParams {
            fqe: g.fqe.clone(),
            library: g.library.clone(),
            threads: g.threads,
        })?;
        let bca = bca.then(|| BcaStage::template(&self.bca)).transpose()?;
        let truth = truth.map(GymTruthStage::template).transpose()?;
        let mut trainings = Vec::new();
        for ah in &self.ahs {
            let base = ah.train_params();
            for &(tr, va, role) in jobs {
                let pair = match role {
                    Role::All { seed } => base.with_seed(first_seed + seed as u32),
                    _ => base.clone(),
                };
                let train = dag.add_task(gym_train_task(
                    &pair, &ah.label, &g.library, g.threads, tr.data, &tr.label,
                )?)?;
                let mut entry = Entry {
                    ah: ah.id.clone(),
                    algo: ah.config.name().to_string(),
                    train: match role {
                        Role::All { seed } if seed > 0 => format!("{} (seed {seed})", tr.label),
                        _ => tr.label.clone(),
                    },
                    role,
                    eval: None,
                    score_input: None,
                    bca_input: None,
                    truth_input: None,
                };
                let mut inputs = EntryInputs::default();
                if let Some(va) = va {
                    let label = format!("{} on {} (fqe)", ah.label, va.label);
                    let ev = dag.add_task(fqe.task(&(train, va.data), label).with_ah(&ah.id))?;
                    entry.eval = Some(va.label.clone());
                    if let Some(b) = &bca
                        && matches!(role, Role::Rrs { .. })
                    {
                        let label = format!("bca {} on {}", ah.label, va.label);
                        inputs.bca = Some(dag.add_task(b.task(&ev, label).with_ah(&ah.id))?);
                    }
                    inputs.score = Some(ev);
                } else if let Some(t) = &truth {
                    let label = format!("{} on {}", ah.label, entry.train);
                    inputs.truth = Some(dag.add_task(t.task(&train, label).with_ah(&ah.id))?);
                }
                trainings.push((entry, inputs));
            }
        }
        let configs = self
            .ahs
            .iter()
            .map(|a| (a.id.clone(), a.train_params()))
            .collect();
        let (params, inputs) = ScoresParams::new(trainings, coverage, self.ope, configs);
        let label = format!("{prefix}scores ({} AH pairs)", self.ahs.len());
        dag.add_task(ScoresStage::task(&params, &inputs, label)?)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::algo::AlgoConfig;
    use crate::ope::Estimator;
    use crate::pipeline::validate::{Ah, Source};
    use crate::stage::{FileParams, FileRef};

    /// A gymnasium pipeline of `ahs` (no Python needed: the source is built, not probed).
    fn pipeline(threads: usize, ahs: Vec<Ah>, user_files: Vec<(FileRef, Vec<u8>)>) -> Pipeline {
        Pipeline {
            name: "g".into(),
            file: "g.yaml".into(),
            seed: 3,
            source: Source::Gym(GymSource {
                env: "Hopper-v5".into(),
                data: GymData::Generate {
                    episodes: 8,
                    policy: None,
                },
                max_steps: 30,
                library: "test".into(),
                fqe: Default::default(),
                threads,
            }),
            rrs: Some((2, 0.5)),
            cv: Vec::new(),
            ahs,
            ope: Estimator::Fqe,
            selectors: vec!["one-split".parse().unwrap()],
            truth: Truth::Rollouts(2),
            bca: Default::default(),
            retrain_seeds: 1,
            replicates: 1,
            pool: Default::default(),
            draws: 10,
            user_files,
            executor: Default::default(),
        }
    }

    fn ah(algo: &str, params: serde_json::Value, files: Vec<FileRef>) -> Ah {
        let config = AlgoConfig::from_params(algo, params.as_object().unwrap()).unwrap();
        Ah {
            id: config.id(),
            label: config.id(),
            config,
            files,
        }
    }

    /// (stage, label) -> key of every planned task.
    fn keys(p: &Pipeline) -> BTreeMap<(String, String), flow_engine::TaskKey> {
        let Source::Gym(g) = &p.source else {
            unreachable!()
        };
        let e = p.expand_gym(g).unwrap();
        e.dag
            .tasks()
            .map(|t| ((t.fingerprint.stage.clone(), t.label.clone()), t.key()))
            .collect()
    }

    #[test]
    fn torch_threads_are_in_the_training_and_fqe_keys_only() {
        let bcq = || {
            vec![ah(
                "d3rlpy-bcq",
                serde_json::json!({"steps": 5}),
                Vec::new(),
            )]
        };
        let one = keys(&pipeline(1, bcq(), Vec::new()));
        let two = keys(&pipeline(2, bcq(), Vec::new()));
        assert_eq!(one.len(), two.len());
        let mut changed = std::collections::BTreeSet::new();
        for (task, key) in &one {
            if two[task] != *key {
                changed.insert(task.0.as_str());
            }
        }
        // The trainings and fits, and everything that reads them; never the data.
        for stage in ["gym-train", "gym-fqe", "gym-truth", "scores", "gym-retrain"] {
            assert!(changed.contains(stage), "{stage}: {changed:?}");
        }
        for stage in ["gym-data", "gym-split", "gym-subset"] {
            assert!(!changed.contains(stage), "{stage}: {changed:?}");
        }
    }

    #[test]
    fn a_command_pair_trains_on_episodes_reading_its_script_by_content() {
        let plan = |script: &[u8]| {
            let file = FileRef {
                path: "train.py".into(),
                file: FileParams::of(script),
            };
            let params = serde_json::json!({
                "command": "{python} {script} {train} {policy}",
                "script": "train.py",
            });
            let cmd = ah("command", params, vec![file.clone()]);
            keys(&pipeline(1, vec![cmd], vec![(file, script.to_vec())]))
        };
        let a = plan(b"print(1)\n");
        let b = plan(b"print(2)\n");
        let trains: Vec<_> = a.keys().filter(|(s, _)| s == "gym-train").collect();
        assert!(!trains.is_empty());
        for t in trains {
            assert!(t.1.starts_with("command{"), "{t:?}");
            assert_ne!(a[t], b[t], "an edited script retrains {t:?}");
        }
        let fqe = a.keys().find(|(s, _)| s == "gym-fqe").unwrap();
        assert_ne!(a[fqe], b[fqe], "and rescores");
        let data = a.keys().find(|(s, _)| s == "gym-data").unwrap();
        assert_eq!(a[data], b[data]);
        assert!(a.keys().any(|(s, l)| s == "file" && l == "file train.py"));
    }
}
