use std::collections::HashSet;
use std::sync::Arc;

use flow_cache::{KeyMap, KeySet, TaskKey};
use petgraph::graph::{DiGraph, NodeIndex};

use crate::error::{Error, Result};
use crate::fingerprint::TaskSpec;

/// The task graph: one node per distinct key, an edge from each input to its consumer.
///
/// Adding a task whose key is already present returns the existing node, which is how
/// identical work planned twice (by two selectors, two pipeline entries) runs once.
///
/// A graph may be one *wave* of a larger one that runs wave after wave, so that only one
/// wave's tasks are in memory at a time (a pipeline's replicates): its tasks may then read
/// tasks of an earlier wave ([`Dag::after`], [`Dag::earlier_key`]). Those are not nodes,
/// are never run here and must be cached by the time this wave runs.
#[derive(Debug, Default, Clone)]
pub struct Dag {
    graph: DiGraph<TaskSpec, ()>,
    by_key: KeyMap<TaskKey, NodeIndex>,
    /// The keys of an earlier wave: adding one of them names it instead.
    prior: Option<Arc<KeySet<TaskKey>>>,
    /// Tasks of earlier waves that tasks of this graph read.
    earlier: KeySet<TaskKey>,
    /// Of those, the ones added again (a shared file's task): their specs, so that
    /// `flow plan --why` can still look into them.
    earlier_specs: KeyMap<TaskKey, TaskSpec>,
}

impl Dag {
    /// An empty graph.
    pub fn new() -> Dag {
        Dag::default()
    }

    /// Adds a typed task (its inputs must already be in the graph) and returns the handle
    /// its readers take. Adding a task that is already there returns the same handle:
    /// that is how one training serves every selector.
    pub fn add_task<K: crate::TaskKind>(
        &mut self,
        task: crate::Task<K>,
    ) -> Result<crate::Dep<K::Output>> {
        self.add(task.into_spec()).map(crate::Dep::new)
    }

    /// An empty wave that runs after the wave whose keys are `prior`: a task of `prior`
    /// added to it (one every replicate shares, such as the data file) becomes a task of
    /// that wave which this one reads, not a node of its own.
    pub fn after(prior: Arc<KeySet<TaskKey>>) -> Dag {
        Dag {
            prior: Some(prior),
            ..Dag::default()
        }
    }

    /// The keys of this graph's tasks, for [`Dag::after`].
    pub fn key_set(&self) -> KeySet<TaskKey> {
        self.by_key.keys().copied().collect()
    }

    /// Names a task planned and run in an earlier wave, known by its key, so that tasks of
    /// this graph may read it (see [`Dag`]).
    pub fn earlier_key(&mut self, key: TaskKey) {
        if !self.by_key.contains_key(&key) {
            self.earlier.insert(key);
        }
    }

    /// The tasks of earlier waves this graph reads, in no particular order.
    pub fn earlier(&self) -> impl Iterator<Item = &TaskKey> {
        self.earlier.iter()
    }

    /// Fails unless every task of an earlier wave that this graph reads has a result: a
    /// wave runs only after the waves before it finished.
    pub fn check_earlier(&self, index: &flow_cache::Index) -> Result<()> {
        // A few keys per wave (the shared data files, the report's inputs): point lookups.
        let mut missing = Vec::new();
        for k in &self.earlier {
            if index.result(k)?.is_none() {
                missing.push(k);
            }
        }
        missing.sort();
        match missing.first() {
            None => Ok(()),
            Some(first) => Err(Error::EarlierWave {
                count: missing.len(),
                first: first.short(),
            }),
        }
    }

    /// Adds an untyped task (its inputs must already be in the graph, or be tasks of an
    /// earlier wave) and returns its key.
    pub fn add(&mut self, task: TaskSpec) -> Result<TaskKey> {
        let key = task.key();
        if self.by_key.contains_key(&key) {
            return Ok(key);
        }
        if self.prior.as_ref().is_some_and(|p| p.contains(&key)) {
            self.earlier.insert(key);
            self.earlier_specs.insert(key, task);
            return Ok(key);
        }
        // One edge per distinct input, in input order. The node is new, so no edge to it
        // exists yet: `add_edge` after a dedup, not `update_edge`, which walks every edge
        // of the input (a dataset feeds tens of thousands of tasks).
        // Most tasks have one to three inputs: those are deduplicated by a scan, not a set.
        let inputs = &task.fingerprint.inputs;
        let mut input_nodes = Vec::with_capacity(inputs.len());
        let mut seen = HashSet::new();
        for input in inputs {
            let Some(&n) = self.by_key.get(input) else {
                if self.earlier.contains(input) {
                    continue;
                }
                return Err(Error::UnknownInput {
                    task: task.label.clone(),
                    input: input.short(),
                });
            };
            let new = if inputs.len() <= 8 {
                !input_nodes.contains(&n)
            } else {
                seen.insert(n)
            };
            if new {
                input_nodes.push(n);
            }
        }
        let node = self.graph.add_node(task);
        for n in input_nodes {
            self.graph.add_edge(n, node, ());
        }
        self.by_key.insert(key, node);
        Ok(key)
    }

    /// Registers every task's fingerprint in the index, building the rows of only those
    /// it does not hold yet.
    pub fn register(&self, index: &flow_cache::Index) -> flow_cache::Result<()> {
        let tasks: Vec<&TaskSpec> = self.tasks().collect();
        let keys: Vec<TaskKey> = tasks.iter().map(|t| t.key()).collect();
        index.register_with(&keys, |i| tasks[i].to_row())
    }

    /// The task with this key: a node, or a task of an earlier wave added again.
    pub fn spec(&self, key: &TaskKey) -> Option<&TaskSpec> {
        self.get(key).or_else(|| self.earlier_specs.get(key))
    }

    /// Number of distinct tasks.
    pub fn len(&self) -> usize {
        self.graph.node_count()
    }

    /// Whether the graph has no task.
    pub fn is_empty(&self) -> bool {
        self.graph.node_count() == 0
    }

    /// The task with this key.
    pub fn get(&self, key: &TaskKey) -> Option<&TaskSpec> {
        self.by_key.get(key).map(|n| &self.graph[*n])
    }

    /// Tasks in insertion order, which is a topological order (inputs are added first).
    pub fn tasks(&self) -> impl Iterator<Item = &TaskSpec> {
        self.graph.node_indices().map(|n| &self.graph[n])
    }

    /// Keys of the tasks that read `key`'s output, in insertion order.
    pub fn consumers(&self, key: &TaskKey) -> Vec<TaskKey> {
        let Some(n) = self.by_key.get(key) else {
            return Vec::new();
        };
        let mut out: Vec<NodeIndex> = self
            .graph
            .neighbors_directed(*n, petgraph::Direction::Outgoing)
            .collect();
        out.sort();
        out.into_iter().map(|m| self.graph[m].key()).collect()
    }

    /// Position of a task in [`Dag::tasks`].
    pub fn position(&self, key: &TaskKey) -> Option<usize> {
        self.by_key.get(key).map(|n| n.index())
    }

    /// Graphviz text.
    pub fn to_dot(&self) -> String {
        let mut s =
            String::from("digraph flow {\n  rankdir=LR;\n  node [shape=box, fontsize=10];\n");
        for t in self.tasks() {
            s.push_str(&format!(
                "  \"{}\" [label=\"{}\"];\n",
                t.key().short(),
                t.label.replace('"', "'")
            ));
        }
        for e in self.graph.edge_indices() {
            if let Some((a, b)) = self.graph.edge_endpoints(e) {
                s.push_str(&format!(
                    "  \"{}\" -> \"{}\";\n",
                    self.graph[a].key().short(),
                    self.graph[b].key().short()
                ));
            }
        }
        s.push_str("}\n");
        s
    }

    /// Mermaid flowchart text.
    pub fn to_mermaid(&self) -> String {
        let mut s = String::from("flowchart LR\n");
        for t in self.tasks() {
            s.push_str(&format!(
                "  t{}[\"{}\"]\n",
                t.key().short(),
                t.label.replace('"', "'")
            ));
        }
        for e in self.graph.edge_indices() {
            if let Some((a, b)) = self.graph.edge_endpoints(e) {
                s.push_str(&format!(
                    "  t{} --> t{}\n",
                    self.graph[a].key().short(),
                    self.graph[b].key().short()
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Fingerprint;
    use serde_json::json;

    #[test]
    fn identical_tasks_are_one_node_and_inputs_must_exist() {
        let mut d = Dag::new();
        let a = d
            .add(TaskSpec::new(
                Fingerprint::new("a", "1", json!(1), vec![]),
                "a",
            ))
            .unwrap();
        let a2 = d
            .add(TaskSpec::new(
                Fingerprint::new("a", "1", json!(1), vec![]),
                "a again",
            ))
            .unwrap();
        assert_eq!(a, a2);
        let b = d
            .add(TaskSpec::new(
                Fingerprint::new("b", "1", json!(1), vec![a]),
                "b",
            ))
            .unwrap();
        assert_eq!(d.len(), 2);
        assert_eq!(d.consumers(&a), vec![b]);
        let orphan = TaskSpec::new(
            Fingerprint::new("c", "1", json!(1), vec![TaskKey::of(b"nope")]),
            "c",
        );
        assert!(d.add(orphan.clone()).is_err());
        // The same input named as a task of an earlier wave: a reader, and no node.
        let mut wave = Dag::new();
        wave.earlier_key(TaskKey::of(b"nope"));
        wave.add(orphan).unwrap();
        assert_eq!(wave.len(), 1);
        assert_eq!(wave.earlier().count(), 1);
        // A wave after `d`: `a` again is `d`'s task, read, not a node.
        let mut next = Dag::after(Arc::new(d.key_set()));
        let a3 = next
            .add(TaskSpec::new(
                Fingerprint::new("a", "1", json!(1), vec![]),
                "a",
            ))
            .unwrap();
        assert_eq!((a3, next.len()), (a, 0));
        assert_eq!(next.earlier().collect::<Vec<_>>(), vec![&a]);
        assert!(d.to_dot().contains("->"));
        assert!(d.to_mermaid().contains("-->"));
    }
}
