//! "Why does this task run again?": the nearest task computed before, and what differs
//! between their fingerprints, recursing into changed inputs down to the first cause
//! (Snakemake's `--reason`, moon's hash diff).
//!
//! A task is pending because no result has its key. Its key is the hash of its
//! fingerprint, so the explanation is a fingerprint diff against the computed task it
//! most likely replaces:
//! 1. a computed task with the same label (the same role in the pipeline), else
//! 2. a computed task of the same kind, no longer planned, sharing the most input keys
//!    (an input that is itself pending counts as shared with the tasks that read the
//!    computed task it replaces), then differing least, counting the differences into
//!    changed inputs (an edited AH pair keeps its data subset but changes its label; its
//!    evaluation is compared with the old evaluation of the same pair, not of a
//!    neighbour on the same subset), else
//! 3. nothing: the task is new.

use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;

use flow_cache::{Index, TaskKey};
use serde_json::Value;

use crate::dag::Dag;
use crate::fingerprint::TaskSpec;

/// At most this many parameter differences are listed per task.
const MAX_PARAM_CHANGES: usize = 8;
/// At most this many changed inputs are listed per task (a score table reads hundreds).
const MAX_INPUT_CHANGES: usize = 4;
/// Input chains are followed at most this deep.
const MAX_DEPTH: usize = 16;
/// A task with at most this many distinct inputs is compared also with the siblings of
/// the tasks its pending inputs replace (a score table's hundreds are not traced).
const MAX_TRACED_INPUTS: usize = 8;

/// One difference between a task and the computed task it is compared with.
#[derive(Debug, Clone, PartialEq)]
pub enum Change {
    /// The kind's implementation version.
    Version {
        /// Version that was computed.
        old: String,
        /// Version planned now.
        new: String,
    },
    /// The stage kind itself.
    Stage {
        /// Kind that was computed.
        old: String,
        /// Kind planned now.
        new: String,
    },
    /// One parameter, by its path in the parameter object (`params.epochs`).
    Param {
        /// Dotted path; list items as `[i]`.
        path: String,
        /// Value computed with (`None`: absent).
        old: Option<Value>,
        /// Value planned (`None`: absent).
        new: Option<Value>,
    },
    /// More parameters differ than are listed.
    MoreParams(usize),
    /// The number of inputs.
    InputCount {
        /// Inputs computed with.
        old: usize,
        /// Inputs planned.
        new: usize,
    },
    /// More inputs changed than are listed.
    MoreInputs(usize),
    /// Input `index` has another key; `reason` says why.
    Input {
        /// Position of the input.
        index: usize,
        /// The planned input's label.
        label: String,
        /// Why the input differs (`None`: its old fingerprint is unknown).
        reason: Option<Box<Reason>>,
    },
}

/// Why a task differs from a computed one.
#[derive(Debug, Clone, PartialEq)]
pub struct Reason {
    /// Key and label of the computed task compared against; `None` when nothing
    /// comparable was computed before.
    pub against: Option<(TaskKey, String)>,
    /// What differs (empty with `against` set: the same fingerprint, so only the result is
    /// missing, e.g. removed by `flow gc` or found corrupt).
    pub changes: Vec<Change>,
}

impl Reason {
    /// Indented text, one change a line.
    pub fn render(&self, indent: usize) -> String {
        let mut s = String::new();
        self.render_into(indent, &mut s);
        s
    }

    fn render_into(&self, indent: usize, s: &mut String) {
        let pad = " ".repeat(indent);
        let Some((key, label)) = &self.against else {
            let _ = writeln!(s, "{pad}new: nothing comparable was computed before");
            return;
        };
        if self.changes.is_empty() {
            let _ = writeln!(
                s,
                "{pad}same fingerprint as computed task {} ({label}); its result is gone",
                key.short()
            );
            return;
        }
        let _ = writeln!(s, "{pad}compared with {} ({label}):", key.short());
        for c in &self.changes {
            match c {
                Change::Version { old, new } => {
                    let _ = writeln!(s, "{pad}  version: {old} -> {new}");
                }
                Change::Stage { old, new } => {
                    let _ = writeln!(s, "{pad}  stage: {old} -> {new}");
                }
                Change::Param { path, old, new } => {
                    let _ = writeln!(s, "{pad}  {path}: {} -> {}", show(old), show(new));
                }
                Change::MoreParams(n) => {
                    let _ = writeln!(s, "{pad}  ... and {n} more parameters");
                }
                Change::InputCount { old, new } => {
                    let _ = writeln!(s, "{pad}  inputs: {old} -> {new}");
                }
                Change::MoreInputs(n) => {
                    let _ = writeln!(s, "{pad}  ... and {n} more inputs changed");
                }
                Change::Input {
                    index,
                    label,
                    reason,
                } => {
                    let _ = writeln!(s, "{pad}  input {index} changed: {label}");
                    match reason {
                        Some(r) => r.render_into(indent + 4, s),
                        None => {
                            let _ = writeln!(s, "{pad}      (its earlier fingerprint is unknown)");
                        }
                    }
                }
            }
        }
    }

    /// Every parameter path that changed, here and in changed inputs (for tests and
    /// summaries).
    pub fn param_paths(&self) -> Vec<String> {
        let mut out = Vec::new();
        for c in &self.changes {
            match c {
                Change::Param { path, .. } => out.push(path.clone()),
                Change::Input {
                    reason: Some(r), ..
                } => out.extend(r.param_paths()),
                _ => {}
            }
        }
        out
    }

    /// Every version change `(old, new)`, here and in changed inputs.
    pub fn versions(&self) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for c in &self.changes {
            match c {
                Change::Version { old, new } => out.push((old.clone(), new.clone())),
                Change::Input {
                    reason: Some(r), ..
                } => out.extend(r.versions()),
                _ => {}
            }
        }
        out
    }
}

fn show(v: &Option<Value>) -> String {
    match v {
        None => "(absent)".into(),
        Some(v) => {
            let s = v.to_string();
            if s.chars().count() > 60 {
                let head: String = s.chars().take(57).collect();
                format!("{head}...")
            } else {
                s
            }
        }
    }
}

/// The differences between two fingerprints' parameters, as leaf paths.
fn param_changes(old: &Value, new: &Value, path: &str, out: &mut Vec<Change>) {
    match (old, new) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => param_changes(x, y, &p, out),
                    (x, y) => out.push(Change::Param {
                        path: p,
                        old: x.cloned(),
                        new: y.cloned(),
                    }),
                }
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                param_changes(x, y, &format!("{path}[{i}]"), out);
            }
        }
        (a, b) if crate::canon::equal(a, b) => {}
        (a, b) => out.push(Change::Param {
            path: if path.is_empty() {
                "params".into()
            } else {
                path.into()
            },
            old: Some(a.clone()),
            new: Some(b.clone()),
        }),
    }
}

/// The fingerprint differences of `new` against `old`. `new_input` and `old_input` look
/// up the specs of input keys on either side, for the recursion into changed inputs.
pub fn diff(
    new: &TaskSpec,
    old: &TaskSpec,
    new_input: &dyn Fn(&TaskKey) -> Option<TaskSpec>,
    old_input: &dyn Fn(&TaskKey) -> Option<TaskSpec>,
) -> Vec<Change> {
    diff_at(new, old, new_input, old_input, 0)
}

fn diff_at(
    new: &TaskSpec,
    old: &TaskSpec,
    new_input: &dyn Fn(&TaskKey) -> Option<TaskSpec>,
    old_input: &dyn Fn(&TaskKey) -> Option<TaskSpec>,
    depth: usize,
) -> Vec<Change> {
    let (a, b) = (&old.fingerprint, &new.fingerprint);
    let mut out = Vec::new();
    if a.stage != b.stage {
        out.push(Change::Stage {
            old: a.stage.clone(),
            new: b.stage.clone(),
        });
    }
    if a.version != b.version {
        out.push(Change::Version {
            old: a.version.clone(),
            new: b.version.clone(),
        });
    }
    let mut params = Vec::new();
    // Parsed here and dropped: a plan explains thousands of tasks.
    if a.params != b.params {
        param_changes(&a.params.value(), &b.params.value(), "", &mut params);
    }
    let extra = params.len().saturating_sub(MAX_PARAM_CHANGES);
    params.truncate(MAX_PARAM_CHANGES);
    out.extend(params);
    if extra > 0 {
        out.push(Change::MoreParams(extra));
    }
    if a.inputs.len() != b.inputs.len() {
        out.push(Change::InputCount {
            old: a.inputs.len(),
            new: b.inputs.len(),
        });
        return out;
    }
    let changed = a
        .inputs
        .iter()
        .zip(&b.inputs)
        .filter(|(x, y)| x != y)
        .count();
    for (i, (ka, kb)) in a
        .inputs
        .iter()
        .zip(&b.inputs)
        .enumerate()
        .filter(|(_, (x, y))| x != y)
        .take(MAX_INPUT_CHANGES)
    {
        let planned = new_input(kb);
        let label = planned
            .as_ref()
            .map(|t| t.label.clone())
            .unwrap_or_else(|| kb.short());
        let reason = match (planned, old_input(ka)) {
            (Some(n), Some(o)) if depth < MAX_DEPTH => Some(Box::new(Reason {
                against: Some((o.key(), o.label.clone())),
                changes: diff_at(&n, &o, new_input, old_input, depth + 1),
            })),
            _ => None,
        };
        out.push(Change::Input {
            index: i,
            label,
            reason,
        });
    }
    if changed > MAX_INPUT_CHANGES {
        out.push(Change::MoreInputs(changed - MAX_INPUT_CHANGES));
    }
    out
}

/// Every task the index knows, and which of them have results, for explaining a plan.
#[derive(Debug, Default)]
pub struct History {
    tasks: HashMap<TaskKey, TaskSpec>,
    /// Computed tasks: key -> finish time.
    computed: HashMap<TaskKey, f64>,
    by_label: HashMap<String, Vec<TaskKey>>,
    /// Input key -> computed tasks reading it.
    by_input: HashMap<TaskKey, Vec<TaskKey>>,
    /// Stage -> computed tasks without inputs.
    roots: HashMap<String, Vec<TaskKey>>,
    /// Planned key -> the computed task it replaces, once found (a chain of pending
    /// inputs is traced once, not once per task reading it).
    memo: std::sync::Mutex<HashMap<TaskKey, Option<TaskKey>>>,
}

impl History {
    /// Reads every registered task and result of an index.
    pub fn from_index(index: &Index) -> crate::Result<History> {
        let mut tasks = Vec::new();
        for row in index.all_tasks()? {
            // A row that no longer decodes cannot be compared with; skip it.
            if let Ok(t) = TaskSpec::from_row(&row) {
                tasks.push(t);
            }
        }
        let computed = index
            .all_results()?
            .into_iter()
            .map(|r| (r.key, r.finished))
            .collect();
        Ok(History::new(tasks, computed))
    }

    /// A history of `tasks`, of which those in `computed` (key -> finish time) have
    /// results.
    pub fn new(tasks: Vec<TaskSpec>, computed: HashMap<TaskKey, f64>) -> History {
        let mut h = History {
            computed,
            ..History::default()
        };
        for t in tasks {
            let key = t.key();
            if h.computed.contains_key(&key) {
                h.by_label.entry(t.label.clone()).or_default().push(key);
                if t.fingerprint.inputs.is_empty() {
                    h.roots.entry(t.stage().to_string()).or_default().push(key);
                }
                let distinct: HashSet<&TaskKey> = t.fingerprint.inputs.iter().collect();
                for i in distinct {
                    h.by_input.entry(*i).or_default().push(key);
                }
            }
            h.tasks.insert(key, t);
        }
        h
    }

    /// The spec of a registered task.
    pub fn task(&self, key: &TaskKey) -> Option<&TaskSpec> {
        self.tasks.get(key)
    }

    /// Why `task` (planned in `dag`, not cached) must run.
    pub fn explain(&self, task: &TaskSpec, dag: &Dag) -> Reason {
        let Some(old) = self.nearest(task, dag) else {
            return Reason {
                against: None,
                changes: Vec::new(),
            };
        };
        let new_input = |k: &TaskKey| dag.spec(k).or_else(|| self.task(k)).cloned();
        let old_input = |k: &TaskKey| self.task(k).cloned();
        Reason {
            against: Some((old.key(), old.label.clone())),
            changes: diff(task, old, &new_input, &old_input),
        }
    }

    fn finished(&self, key: &TaskKey) -> f64 {
        self.computed.get(key).copied().unwrap_or(f64::NEG_INFINITY)
    }

    /// The computed task `task` most likely replaces (see the module doc).
    fn nearest(&self, task: &TaskSpec, dag: &Dag) -> Option<&TaskSpec> {
        self.nearest_at(task, dag, 0)
    }

    fn nearest_at(&self, task: &TaskSpec, dag: &Dag, depth: usize) -> Option<&TaskSpec> {
        let key = task.key();
        let known = self.memo.lock().ok().and_then(|m| m.get(&key).copied());
        if let Some(found) = known {
            return found.and_then(|k| self.tasks.get(&k));
        }
        let found = self.nearest_uncached(task, dag, depth);
        if let Ok(mut m) = self.memo.lock() {
            m.insert(key, found.map(TaskSpec::key));
        }
        found
    }

    fn nearest_uncached(&self, task: &TaskSpec, dag: &Dag, depth: usize) -> Option<&TaskSpec> {
        let key = task.key();
        if let Some(keys) = self.by_label.get(&task.label) {
            let best = keys
                .iter()
                .filter(|k| **k != key)
                .max_by(|a, b| self.finished(a).total_cmp(&self.finished(b)));
            if let Some(k) = best {
                return self.tasks.get(k);
            }
        }
        // Candidates: computed tasks of the same kind no longer planned that read one of
        // this task's inputs, or the task that input replaces (a training's true value
        // reads nothing the old one read; its training replaces the old one's).
        let mut shared: HashMap<TaskKey, usize> = HashMap::new();
        let distinct: HashSet<&TaskKey> = task.fingerprint.inputs.iter().collect();
        let trace = depth < MAX_DEPTH && distinct.len() <= MAX_TRACED_INPUTS;
        for i in distinct {
            let mut read = self
                .by_input
                .get(i)
                .into_iter()
                .flatten()
                .collect::<Vec<_>>();
            if trace
                && !self.computed.contains_key(i)
                && let Some(input) = dag.spec(i)
                && let Some(before) = self.nearest_at(input, dag, depth + 1)
            {
                read.extend(self.by_input.get(&before.key()).into_iter().flatten());
            }
            for c in read {
                *shared.entry(*c).or_default() += 1;
            }
        }
        if task.fingerprint.inputs.is_empty() {
            for c in self.roots.get(task.stage()).into_iter().flatten() {
                shared.insert(*c, 0);
            }
        }
        let new_input = |k: &TaskKey| dag.spec(k).or_else(|| self.task(k)).cloned();
        let old_input = |k: &TaskKey| self.task(k).cloned();
        let mut best: Option<(&TaskSpec, (usize, usize, f64))> = None;
        for (k, n) in shared {
            if k == key || dag.spec(&k).is_some() {
                continue;
            }
            let Some(c) = self.tasks.get(&k) else {
                continue;
            };
            if c.stage() != task.stage() {
                continue;
            }
            // The differences counted into the changed inputs, so that of two siblings
            // reading the same data, the one whose own inputs match best is chosen.
            let d = weight(&diff_at(task, c, &new_input, &old_input, MAX_DEPTH - 4));
            // More shared inputs, then fewer differences, then the latest.
            let score = (n, usize::MAX - d, self.finished(&k));
            let better = match &best {
                None => true,
                Some((_, s)) => {
                    (score.0, score.1) > (s.0, s.1)
                        || ((score.0, score.1) == (s.0, s.1) && score.2 > s.2)
                }
            };
            if better {
                best = Some((c, score));
            }
        }
        best.map(|(c, _)| c)
    }
}

/// The number of differences a diff lists, counting into changed inputs.
fn weight(changes: &[Change]) -> usize {
    changes
        .iter()
        .map(|c| match c {
            Change::MoreParams(n) | Change::MoreInputs(n) => *n,
            Change::InputCount { old, new } => old.abs_diff(*new).max(1) * 8,
            Change::Input {
                reason: Some(r), ..
            } => weight(&r.changes).max(1),
            _ => 1,
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Fingerprint;
    use serde_json::json;

    fn spec(
        stage: &str,
        version: &str,
        params: Value,
        inputs: Vec<TaskKey>,
        label: &str,
    ) -> TaskSpec {
        TaskSpec::new(Fingerprint::new(stage, version, params, inputs), label)
    }

    /// data -> train(epochs) -> eval, computed once; then replanned with a change.
    fn world(epochs: u64, train_version: &str, seed: u64) -> (Vec<TaskSpec>, Dag) {
        let data = spec("data", "1", json!({"seed": seed}), vec![], "data");
        let train = spec(
            "train",
            train_version,
            json!({"algo": "bc", "params": {"epochs": epochs, "hidden": [64, 64]}}),
            vec![data.key()],
            &format!("train bc{{epochs={epochs}}}"),
        );
        let other = spec(
            "train",
            "1",
            json!({"algo": "pmdp", "params": {"beta": 0.1}}),
            vec![data.key()],
            "train pmdp",
        );
        let eval = spec(
            "eval",
            "1",
            json!({"estimator": "wis"}),
            vec![train.key(), data.key()],
            &format!("eval bc{{epochs={epochs}}}"),
        );
        let all = vec![data, train, other, eval];
        let mut dag = Dag::new();
        for t in &all {
            dag.add(t.clone()).unwrap();
        }
        (all, dag)
    }

    fn history(tasks: Vec<TaskSpec>) -> History {
        let computed = tasks.iter().map(|t| (t.key(), 1.0)).collect();
        History::new(tasks, computed)
    }

    #[test]
    fn an_edited_parameter_is_named_through_the_new_label() {
        let (before, _) = world(15, "1", 7);
        let h = history(before);
        let (_, dag) = world(20, "1", 7);
        let train = dag
            .tasks()
            .find(|t| t.label == "train bc{epochs=20}")
            .unwrap();
        let r = h.explain(train, &dag);
        assert_eq!(r.against.as_ref().unwrap().1, "train bc{epochs=15}");
        assert_eq!(r.param_paths(), vec!["params.epochs".to_string()]);
        let text = r.render(2);
        assert!(text.contains("params.epochs: 15 -> 20"), "{text}");
        // The evaluation reruns because its input did.
        let eval = dag
            .tasks()
            .find(|t| t.label == "eval bc{epochs=20}")
            .unwrap();
        let r = h.explain(eval, &dag);
        assert!(
            matches!(r.changes[0], Change::Input { index: 0, .. }),
            "{r:?}"
        );
        assert_eq!(r.param_paths(), vec!["params.epochs".to_string()]);
    }

    #[test]
    fn a_version_bump_is_named() {
        let (before, _) = world(15, "1+bc.1", 7);
        let h = history(before);
        let (_, dag) = world(15, "1+bc.2", 7);
        let train = dag
            .tasks()
            .find(|t| t.stage() == "train" && t.label.contains("bc"))
            .unwrap();
        let r = h.explain(train, &dag);
        assert_eq!(
            r.versions(),
            vec![("1+bc.1".to_string(), "1+bc.2".to_string())]
        );
        assert!(r.render(0).contains("version: 1+bc.1 -> 1+bc.2"));
    }

    #[test]
    fn a_changed_root_recurses_to_the_first_cause() {
        let (before, _) = world(15, "1", 7);
        let h = history(before);
        let (_, dag) = world(15, "1", 8);
        let eval = dag.tasks().find(|t| t.stage() == "eval").unwrap();
        let r = h.explain(eval, &dag);
        // eval <- train <- data(seed): the seed is named, two inputs deep.
        assert_eq!(
            r.param_paths(),
            vec!["seed".to_string(), "seed".to_string()]
        );
        assert!(r.render(0).contains("seed: 7 -> 8"), "{}", r.render(0));
    }

    #[test]
    fn many_changed_inputs_are_cut_after_a_few() {
        let root = |i: u64| spec("data", "1", json!({"i": i}), vec![], "d");
        let olds: Vec<TaskSpec> = (0..10).map(root).collect();
        let news: Vec<TaskSpec> = (10..20).map(root).collect();
        let table = |xs: &[TaskSpec]| {
            spec(
                "scores",
                "1",
                json!({}),
                xs.iter().map(|t| t.key()).collect(),
                "scores",
            )
        };
        let none = |_: &TaskKey| None;
        let d = diff(&table(&news), &table(&olds), &none, &none);
        assert_eq!(d.len(), MAX_INPUT_CHANGES + 1);
        assert_eq!(d.last(), Some(&Change::MoreInputs(10 - MAX_INPUT_CHANGES)));
    }

    /// A grid of two pairs on one subset, each with an evaluation and a true value; then
    /// the grid's shared parameter is edited, so every pair changes at once.
    fn grid(t: f64) -> (Vec<TaskSpec>, Dag) {
        let data = spec("data", "1", json!({"seed": 1}), vec![], "data");
        let mut all = vec![data.clone()];
        for h in [8, 16] {
            let id = format!("bcq{{h={h},t={t}}}");
            let train = spec(
                "train",
                "1",
                json!({"algo": {"h": h, "t": t}}),
                vec![data.key()],
                &format!("train {id}"),
            );
            let eval = spec(
                "eval",
                "1",
                json!({}),
                vec![train.key(), data.key()],
                &format!("eval {id}"),
            );
            let truth = spec(
                "truth",
                "1",
                json!({}),
                vec![train.key()],
                &format!("truth {id}"),
            );
            all.extend([train, eval, truth]);
        }
        let mut dag = Dag::new();
        for t in &all {
            dag.add(t.clone()).unwrap();
        }
        (all, dag)
    }

    #[test]
    fn siblings_are_told_apart_by_their_inputs_and_an_only_input_is_traced() {
        let (before, _) = grid(0.5);
        let h = history(before);
        let (_, dag) = grid(0.3);
        for stage in ["eval", "truth"] {
            let t = dag
                .tasks()
                .find(|t| t.label == format!("{stage} bcq{{h=16,t=0.3}}"))
                .unwrap();
            let r = h.explain(t, &dag);
            assert_eq!(
                r.against.as_ref().map(|a| a.1.as_str()),
                Some(format!("{stage} bcq{{h=16,t=0.5}}").as_str()),
                "{}",
                r.render(0)
            );
            assert_eq!(
                r.param_paths(),
                vec!["algo.t".to_string()],
                "{}",
                r.render(0)
            );
        }
    }

    #[test]
    fn a_task_with_no_relative_is_new() {
        let h = history(Vec::new());
        let (_, dag) = world(15, "1", 7);
        let t = dag.tasks().next().unwrap();
        let r = h.explain(t, &dag);
        assert_eq!(r.against, None);
        assert!(r.render(0).contains("new"));
    }

    #[test]
    fn lists_are_diffed_by_position_and_long_diffs_are_cut() {
        let mut out = Vec::new();
        param_changes(
            &json!({"h": [32, 32]}),
            &json!({"h": [32, 64]}),
            "",
            &mut out,
        );
        assert_eq!(
            out,
            vec![Change::Param {
                path: "h[1]".into(),
                old: Some(json!(32)),
                new: Some(json!(64))
            }]
        );
        let obj = |d: u64| -> Value {
            Value::Object((0..20u64).map(|i| (i.to_string(), json!(i + d))).collect())
        };
        let a = spec("s", "1", obj(0), vec![], "s");
        let b = spec("s", "1", obj(1), vec![], "s");
        let none = |_: &TaskKey| None;
        let d = diff(&b, &a, &none, &none);
        assert_eq!(d.len(), MAX_PARAM_CHANGES + 1);
        assert_eq!(d.last(), Some(&Change::MoreParams(20 - MAX_PARAM_CHANGES)));
    }
}
