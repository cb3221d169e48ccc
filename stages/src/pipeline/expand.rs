use std::collections::BTreeMap;

use flow_engine::{Dag, Fingerprint, TaskKey, TaskSpec};
use serde_json::{Value, json};

use super::selector::SelectorName;
use super::spec::Truth;
use super::validate::{Pipeline, Source};
use crate::algo::AlgoConfig;
use crate::data::DomainKind;
use crate::stage::kinds;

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

/// The readable id of an AH pair: the algorithm and its non-default parameters, sorted by
/// name, e.g. `bc{epochs=15,hidden=[32,32]}`. Equal configurations get equal ids.
pub fn ah_id(cfg: &AlgoConfig) -> String {
    let params = cfg.canonical_params();
    let defaults = AlgoConfig::from_params(cfg.name(), &Default::default())
        .ok()
        .map(|d| d.canonical_params());
    let mut parts = Vec::new();
    if let Some(obj) = params.as_object() {
        for (k, v) in obj {
            if k == "command" {
                continue;
            }
            let default = defaults.as_ref().and_then(|d| d.get(k));
            if default != Some(v) {
                parts.push(format!("{k}={}", compact(v)));
            }
        }
    }
    let mut id = if parts.is_empty() {
        cfg.name().to_string()
    } else {
        format!("{}{{{}}}", cfg.name(), parts.join(","))
    };
    if let AlgoConfig::Command(c) = cfg {
        id.push('@');
        id.push_str(&blake3::hash(c.command.as_bytes()).to_hex()[..6]);
    }
    id
}

fn compact(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The train task of an AH pair on a subset. The planner and the retrain stage both build
/// train tasks through here, so a selector's retraining is the very task the oracle plans.
pub fn train_task(cfg: &AlgoConfig, subset: TaskKey, subset_label: &str) -> TaskSpec {
    let id = ah_id(cfg);
    let params = json!({"algo": cfg.name(), "params": cfg.canonical_params()});
    TaskSpec::new(
        Fingerprint::new(kinds::TRAIN.0, kinds::TRAIN.1, params, vec![subset]),
        format!("train {id} on {subset_label}"),
    )
    .with_ah(id)
}

/// The true-value task of a trained policy.
pub fn truth_task(truth: Truth, domain: DomainKind, train: &TaskSpec) -> TaskSpec {
    let params = json!({"truth": truth, "domain": domain});
    let label = train.label.replacen("train ", "truth of ", 1);
    let mut t = TaskSpec::new(
        Fingerprint::new(kinds::TRUTH.0, kinds::TRUTH.1, params, vec![train.key()]),
        label,
    );
    t.ah = train.ah.clone();
    t
}

fn task(
    kind: (&str, &str),
    params: Value,
    inputs: Vec<TaskKey>,
    label: impl Into<String>,
) -> TaskSpec {
    TaskSpec::new(Fingerprint::new(kind.0, kind.1, params, inputs), label)
}

/// A named data subset in the graph.
#[derive(Debug, Clone)]
struct Subset {
    key: TaskKey,
    label: String,
}

/// What one evaluation means to the score table.
fn role(kind: &str, extra: Value) -> Value {
    let mut v = json!({"role": kind});
    if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    v
}

impl Pipeline {
    /// Expands the checked pipeline into its task graph. Pure: reads nothing, runs nothing.
    pub fn expand(&self) -> flow_engine::Result<Expanded> {
        let mut dag = Dag::new();
        let mut external = Vec::new();

        let dataset = match &self.source {
            Source::Simulated { domain, trajectories, policy, epsilon } => dag.add(task(
                kinds::DATASET,
                json!({"env": domain, "trajectories": trajectories, "policy": policy, "epsilon": epsilon, "seed": self.seed}),
                vec![],
                format!("simulate {} x{trajectories} ({policy}, epsilon {epsilon})", domain.name()),
            ))?,
            Source::Csv { path, format, bytes } => {
                let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
                let file = task(
                    kinds::FILE,
                    json!({"blake3": blake3::hash(bytes).to_hex().to_string(), "len": bytes.len()}),
                    vec![],
                    format!("file {name}"),
                );
                let file_key = dag.add(file.clone())?;
                external.push(ExternalInput { spec: file, bytes: bytes.clone() });
                dag.add(task(kinds::DATASET, json!({"format": format}), vec![file_key], format!("import {name} ({format})")))?
            }
        };

        let subset = |dag: &mut Dag,
                      params: Value,
                      inputs: Vec<TaskKey>,
                      label: String|
         -> flow_engine::Result<Subset> {
            let key = dag.add(task(
                kinds::SUBSET,
                params,
                inputs,
                format!("subset {label}"),
            ))?;
            Ok(Subset { key, label })
        };
        let all = subset(
            &mut dag,
            json!({"side": "all"}),
            vec![dataset],
            "all".into(),
        )?;

        // Partitions.
        let mut rrs: Vec<(Subset, Subset)> = Vec::new();
        if let Some((repeats, valid_fraction)) = self.rrs {
            for k in 0..repeats {
                let split = dag.add(task(
                    kinds::SPLIT,
                    json!({"kind": "rrs", "index": k, "valid_fraction": valid_fraction, "seed": self.seed}),
                    vec![dataset],
                    format!("split rrs-{}", k + 1),
                ))?;
                let tr = subset(
                    &mut dag,
                    json!({"side": "train"}),
                    vec![dataset, split],
                    format!("rrs-{}/train", k + 1),
                )?;
                let va = subset(
                    &mut dag,
                    json!({"side": "valid"}),
                    vec![dataset, split],
                    format!("rrs-{}/valid", k + 1),
                )?;
                rrs.push((tr, va));
            }
        }
        let mut folds: BTreeMap<usize, Vec<(Subset, Subset)>> = BTreeMap::new();
        for &m in &self.cv {
            let split = dag.add(task(
                kinds::SPLIT,
                json!({"kind": "cv", "folds": m, "seed": self.seed}),
                vec![dataset],
                format!("split cv-{m}"),
            ))?;
            let mut v = Vec::new();
            for j in 0..m {
                let tr = subset(
                    &mut dag,
                    json!({"side": "complement", "fold": j}),
                    vec![dataset, split],
                    format!("cv{m}-{}/train", j + 1),
                )?;
                let va = subset(
                    &mut dag,
                    json!({"side": "fold", "fold": j}),
                    vec![dataset, split],
                    format!("cv{m}-{}/valid", j + 1),
                )?;
                v.push((tr, va));
            }
            folds.insert(m, v);
        }

        // Every (train subset, evaluation subset, role) an AH needs.
        let mut jobs: Vec<(&Subset, Option<&Subset>, Value)> = Vec::new();
        for (k, (tr, va)) in rrs.iter().enumerate() {
            jobs.push((
                tr,
                Some(va),
                role("rrs", json!({"split": k, "swap": false})),
            ));
            if self.needs_swaps() {
                jobs.push((va, Some(tr), role("rrs", json!({"split": k, "swap": true}))));
            }
        }
        for (m, v) in &folds {
            for (j, (tr, va)) in v.iter().enumerate() {
                jobs.push((tr, Some(va), role("cv", json!({"folds": m, "fold": j}))));
            }
        }
        let with_oracle = self.selectors.contains(&SelectorName::Oracle);
        if with_oracle {
            jobs.push((&all, None, role("all", json!({}))));
        }
        let bca = self.selectors.contains(&SelectorName::Bca);

        let mut layout = Vec::new();
        let mut score_inputs = Vec::new();
        let est = json!({"estimator": self.ope});
        for ah in &self.ahs {
            for (tr, va, role) in &jobs {
                let train = train_task(&ah.config, tr.key, &tr.label);
                let train_key = dag.add(train.clone())?;
                let mut entry = json!({"ah": ah.id, "algo": ah.config.name(), "train": tr.label});
                if let Some(o) = entry.as_object_mut() {
                    o.extend(role.as_object().cloned().unwrap_or_default());
                }
                if let Some(va) = va {
                    let ev = task(
                        kinds::EVALUATE,
                        est.clone(),
                        vec![train_key, va.key],
                        format!("evaluate {} on {} ({})", ah.id, va.label, self.ope),
                    )
                    .with_ah(&ah.id);
                    let ev_key = dag.add(ev)?;
                    entry["eval"] = json!(va.label);
                    entry["score_input"] = json!(score_inputs.len());
                    score_inputs.push(ev_key);
                    if bca && role["role"] == "rrs" && role["split"] == 0 && role["swap"] == false {
                        let b = task(
                            kinds::BCA,
                            json!({"resamples": self.bca.resamples, "alpha": self.bca.alpha}),
                            vec![ev_key],
                            format!("bca {} on {}", ah.id, va.label),
                        )
                        .with_ah(&ah.id);
                        entry["bca_input"] = json!(score_inputs.len());
                        score_inputs.push(dag.add(b)?);
                    }
                }
                if self.truth != Truth::None {
                    let t = truth_task(self.truth, self.domain, &train);
                    entry["truth_input"] = json!(score_inputs.len());
                    score_inputs.push(dag.add(t)?);
                }
                layout.push(entry);
            }
        }
        let configs: serde_json::Map<String, Value> = self
            .ahs
            .iter()
            .map(|a| {
                (
                    a.id.clone(),
                    json!({"algo": a.config.name(), "params": a.config.canonical_params()}),
                )
            })
            .collect();
        let scores = dag.add(task(
            kinds::SCORES,
            json!({"layout": layout, "estimator": self.ope, "configs": configs}),
            score_inputs,
            format!("scores ({} AH pairs)", self.ahs.len()),
        ))?;

        let mut report_inputs = vec![scores];
        for sel in &self.selectors {
            let s = dag.add(task(
                kinds::SELECT,
                json!({"selector": sel.to_string()}),
                vec![scores],
                format!("select {sel}"),
            ))?;
            let r = dag.add(task(
                kinds::RETRAIN,
                json!({"selector": sel.to_string(), "truth": self.truth, "domain": self.domain}),
                vec![s, all.key],
                format!("retrain {sel} choice on all"),
            ))?;
            report_inputs.push(r);
        }
        let report = dag.add(task(
            kinds::REPORT,
            json!({"selectors": self.selectors.iter().map(|s| s.to_string()).collect::<Vec<_>>(), "truth": self.truth, "estimator": self.ope}),
            report_inputs,
            "report",
        ))?;
        Ok(Expanded {
            dag,
            external,
            report,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pipeline(selectors: &str, extra_ah: &str) -> Pipeline {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.yaml");
        std::fs::write(
            &p,
            format!(
                "name: t\nseed: 1\ndataset: {{env: sepsis-pomdp, trajectories: 50}}\nsplits:\n  rrs: {{repeats: 3}}\n  cv: [5]\n\
                 algorithms:\n  - algo: bc\n    grid: {{epochs: [1, 2]}}\n  - algo: pmdp\n{extra_ah}ope: wis\nselectors: [{selectors}]\n"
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
        assert_eq!(count(&e, "bca"), h);
        assert_eq!(count(&e, "select"), 8);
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
        assert_eq!(new.len() - old.len(), 3 + 5 + 1, "3 rrs + 5 folds + all");
    }

    #[test]
    fn ah_ids_list_non_default_params() {
        let m: serde_json::Map<String, Value> =
            serde_json::from_str(r#"{"epochs": 15, "hidden": [32, 32]}"#).unwrap();
        let cfg = AlgoConfig::from_params("bc", &m).unwrap();
        assert_eq!(ah_id(&cfg), "bc{epochs=15,hidden=[32,32]}");
        assert_eq!(
            ah_id(&AlgoConfig::from_params("bcq", &Default::default()).unwrap()),
            "bcq"
        );
    }
}
