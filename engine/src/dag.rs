use std::collections::HashSet;

use flow_cache::{KeyMap, TaskKey};
use petgraph::graph::{DiGraph, NodeIndex};

use crate::error::{Error, Result};
use crate::fingerprint::TaskSpec;

/// The task graph: one node per distinct key, an edge from each input to its consumer.
///
/// Adding a task whose key is already present returns the existing node, which is how
/// identical work planned twice (by two selectors, two pipeline entries) runs once.
#[derive(Debug, Default, Clone)]
pub struct Dag {
    graph: DiGraph<TaskSpec, ()>,
    by_key: KeyMap<TaskKey, NodeIndex>,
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

    /// Adds an untyped task (its inputs must already be in the graph) and returns its key.
    pub fn add(&mut self, task: TaskSpec) -> Result<TaskKey> {
        let key = task.key();
        if self.by_key.contains_key(&key) {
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
            let n = *self.by_key.get(input).ok_or_else(|| Error::UnknownInput {
                task: task.label.clone(),
                input: input.short(),
            })?;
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
        assert!(d.add(orphan).is_err());
        assert!(d.to_dot().contains("->"));
        assert!(d.to_mermaid().contains("-->"));
    }
}
