//! The task graph of a pipeline on a gymnasium dataset: the same layout as a tabular
//! pipeline's (RRS splits with their swaps, M-fold partitions, every AH pair trained on
//! every subset and scored on its other side, all-data trainings for the true values, one
//! score table, a choice and a retraining per selector, one report), built from the
//! continuous-control kinds of `stage::gym`. The score table, the selectors, the BCa
//! bounds and the report are the tabular ones.

use flow_engine::{Bytes, Dag, Dep, TaskKind};

use super::expand::{ExternalInput, Job, SplitKinds, Subset, ingest};
use super::gym::{GymComponent, GymData, GymSource};
use super::validate::Pipeline;
use crate::data::Episodes;
use crate::sim::Truth;
use crate::stage::SplitArtifact;
use crate::stage::bca::BcaStage;
use crate::stage::coverage::{Coverage, CoverageParams};
use crate::stage::gym::coverage::GymCoverageStage;
use crate::stage::gym::data::{
    GymBehavior, GymComponentParams, GymDataInputs, GymDataParams, GymDataStage,
};
use crate::stage::gym::fqe::{GymFqeParams, GymFqeStage};
use crate::stage::gym::retrain::{GymRetrainParams, GymRetrainStage};
use crate::stage::gym::split::GymSplitStage;
use crate::stage::gym::subset::GymSubsetStage;
use crate::stage::gym::train::gym_train_task;
use crate::stage::gym::truth::{GymTruthParams, GymTruthStage};
use crate::stage::report::{ReplicateInputs, ReportInputs};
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
    /// The tasks of replicates `reps` of a gymnasium pipeline, without the report
    /// ([`Pipeline::expand_replicates`]). Pure: reads nothing, runs nothing.
    pub(super) fn gym_replicates(
        &self,
        mut dag: Dag,
        g: &GymSource,
        reps: std::ops::Range<u32>,
    ) -> flow_engine::Result<(Dag, Vec<ExternalInput>, ReportInputs)> {
        let mut external = Vec::new();
        // The files every replicate reads: the user's data, or the behaviour policies.
        let read: Vec<(&std::path::PathBuf, &Vec<u8>)> = match &g.data {
            GymData::Import { path, bytes, .. } => vec![(path, bytes)],
            GymData::Generate { policy, .. } => policy.iter().map(|(p, b)| (p, b)).collect(),
            GymData::Mixture { components } => components
                .iter()
                .filter_map(|c| c.policy.as_ref().map(|(p, b)| (p, b)))
                .collect(),
        };
        let mut files: Vec<Dep<Bytes>> = Vec::with_capacity(read.len());
        for (path, bytes) in read {
            files.push(ingest(&mut dag, &mut external, path, bytes)?.0);
        }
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
        for r in reps {
            let rep = self.gym_replicate(&mut dag, g, r, &files, truth.as_ref())?;
            inputs.replicates.push(rep);
        }
        Ok((dag, external, inputs))
    }

    /// One replicate: its dataset, partitions, trainings, score table and retrainings.
    fn gym_replicate(
        &self,
        dag: &mut Dag,
        g: &GymSource,
        r: u32,
        files: &[Dep<Bytes>],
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
            GymData::Mixture { components } => (
                GymDataParams::Mixture {
                    env: g.env.clone(),
                    components: components
                        .iter()
                        .map(|c| GymComponentParams {
                            behavior: match c.policy {
                                None => GymBehavior::Random,
                                Some(_) => GymBehavior::Policy,
                            },
                            episodes: c.episodes,
                        })
                        .collect(),
                    max_steps: g.max_steps,
                    seed: self.seed,
                    replicate: r,
                    library: g.library.clone(),
                },
                format!(
                    "{prefix}generate {} x{} ({})",
                    g.env,
                    g.data.generated().unwrap_or_default(),
                    mixture_label(components)
                ),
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
        let inputs = GymDataInputs {
            files: files.to_vec(),
        };
        let dataset = dag.add_task(GymDataStage::task(&params, &inputs, label)?)?;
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

/// A mixture's components for its dataset's label: `hopper-medium.json x25 + random x5`.
fn mixture_label(components: &[GymComponent]) -> String {
    components
        .iter()
        .map(|c| {
            let name = match &c.policy {
                None => "random".to_string(),
                Some((p, _)) => p
                    .file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned(),
            };
            format!("{name} x{}", c.episodes)
        })
        .collect::<Vec<_>>()
        .join(" + ")
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::algo::AlgoConfig;
    use crate::ope::Estimator;
    use crate::pipeline::validate::{Ah, Source};
    use crate::stage::file::FileStage;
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
            slice: None,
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
        let e = p.expand().unwrap();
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

    /// `p` on other data.
    fn on(data: GymData) -> Pipeline {
        let mut p = pipeline(1, Vec::new(), Vec::new());
        if let Source::Gym(g) = &mut p.source {
            g.data = data;
        }
        p
    }

    /// The fingerprint and key of the dataset task of `p`'s first replicate.
    fn data_task(p: &Pipeline) -> flow_engine::TaskSpec {
        let e = p.expand().unwrap();
        let t = e
            .dag
            .tasks()
            .find(|t| t.fingerprint.stage == "gym-data")
            .unwrap();
        t.clone()
    }

    fn policy(name: &str, bytes: &[u8]) -> Option<(std::path::PathBuf, Vec<u8>)> {
        Some((name.into(), bytes.to_vec()))
    }

    fn component(episodes: usize, p: Option<(std::path::PathBuf, Vec<u8>)>) -> GymComponent {
        GymComponent {
            episodes,
            policy: p,
        }
    }

    #[test]
    fn a_single_policy_dataset_hashes_what_it_hashed_before_mixtures() {
        let t = data_task(&on(GymData::Generate {
            episodes: 8,
            policy: policy("medium.json", b"{\"kind\": \"mlp\"}"),
        }));
        // Its parameters, byte for byte as before `mixture` existed, and one input: the
        // policy file's task (keyed by its bytes).
        let params = serde_json::json!({
            "source": "generate",
            "env": "Hopper-v5",
            "behavior": "policy",
            "episodes": 8,
            "max_steps": 30,
            "seed": 3,
            "library": "test",
        });
        assert_eq!(*t.fingerprint.params, params);
        let file = FileStage::task(&FileParams::of(b"{\"kind\": \"mlp\"}"), &(), "f")
            .unwrap()
            .dep()
            .key();
        assert_eq!(t.fingerprint.inputs, vec![file]);
        assert_eq!(t.fingerprint.version, crate::stage::gym::versioned("1"));
        assert_eq!(t.label, "generate Hopper-v5 x8");
        // The whole key but for the worker's hash (which every continuous key holds, and
        // which changes with any edit of the worker), pinned.
        let fixed = flow_engine::Fingerprint {
            version: "1".into(),
            ..t.fingerprint.clone()
        };
        assert_eq!(
            fixed.key().to_hex(),
            "5007a842c95039f0dd277cbbdae51c1145054fee19a6646e81aa71aa41929863",
            "the key of a single-policy dataset changed"
        );
        // Random data read no file.
        let r = data_task(&on(GymData::Generate {
            episodes: 8,
            policy: None,
        }));
        assert_eq!(r.fingerprint.params["behavior"], "random");
        assert!(r.fingerprint.inputs.is_empty());
    }

    #[test]
    fn a_mixtures_dataset_key_changes_with_each_component() {
        let medium = || policy("medium.json", b"medium");
        let expert = || policy("expert.json", b"expert");
        let mix = |c: Vec<GymComponent>| data_task(&on(GymData::Mixture { components: c }));
        let base = mix(vec![component(4, medium()), component(4, expert())]);
        assert_eq!(
            base.label,
            "generate Hopper-v5 x8 (medium.json x4 + expert.json x4)"
        );
        assert_eq!(base.fingerprint.params["source"], "mixture");
        assert_eq!(base.fingerprint.inputs.len(), 2);
        let variants = [
            mix(vec![component(5, medium()), component(4, expert())]),
            mix(vec![component(4, medium()), component(3, expert())]),
            mix(vec![component(4, expert()), component(4, medium())]),
            mix(vec![
                component(4, medium()),
                component(4, policy("expert.json", b"other")),
            ]),
            mix(vec![component(4, medium()), component(4, None)]),
            mix(vec![
                component(4, medium()),
                component(4, expert()),
                component(1, None),
            ]),
        ];
        let mut keys = std::collections::BTreeSet::from([base.key()]);
        for v in &variants {
            assert!(keys.insert(v.key()), "{}", v.label);
        }
        // Not the key of either policy's own dataset, nor of the other's.
        for (n, p) in [(8, medium()), (8, expert()), (4, medium())] {
            let one = data_task(&on(GymData::Generate {
                episodes: n,
                policy: p,
            }));
            assert!(keys.insert(one.key()), "{}", one.label);
        }
        // The same mixture, the same key; a random component reads no file.
        assert_eq!(
            mix(vec![component(4, medium()), component(4, expert())]).key(),
            base.key()
        );
        let r = mix(vec![component(2, None), component(4, expert())]);
        assert_eq!(r.fingerprint.inputs.len(), 1);
        assert_eq!(r.fingerprint.params["components"][0]["behavior"], "random");
    }
}
