use std::collections::BTreeSet;

use flow_engine::Dag;

use super::{Failure, Outcome, emit, load_pipeline};
use crate::cli::{DagArgs, DagFormat};

/// `flow dag`: the task graph as Graphviz or Mermaid text; with `--stages`, the graph of
/// task kinds (Snakemake's `--rulegraph`): one node per kind with its task count, an
/// edge wherever a task of one kind reads a task of another.
pub fn dag(a: DagArgs) -> Outcome {
    let pipeline = load_pipeline(&a.pipeline)?;
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
    let dag = &expanded.dag;
    match (a.format, a.stages) {
        (DagFormat::Dot, false) => emit(&dag.to_dot()),
        (DagFormat::Mermaid, false) => emit(&dag.to_mermaid()),
        (format, true) => emit(&stage_graph(dag).render(format)),
    }
    Ok(crate::exit_code::OK)
}

/// The kinds of a graph in the order their first task was planned, with their task
/// counts, and the edges between kinds.
struct StageGraph {
    kinds: Vec<(String, usize)>,
    edges: BTreeSet<(usize, usize)>,
}

fn stage_graph(dag: &Dag) -> StageGraph {
    let mut kinds: Vec<(String, usize)> = Vec::new();
    let index = |kinds: &mut Vec<(String, usize)>, stage: &str| match kinds
        .iter()
        .position(|(k, _)| k == stage)
    {
        Some(i) => i,
        None => {
            kinds.push((stage.to_string(), 0));
            kinds.len() - 1
        }
    };
    let mut edges = BTreeSet::new();
    for t in dag.tasks() {
        let to = index(&mut kinds, t.stage());
        kinds[to].1 += 1;
        for input in &t.fingerprint.inputs {
            if let Some(i) = dag.get(input) {
                let from = index(&mut kinds, i.stage());
                edges.insert((from, to));
            }
        }
    }
    StageGraph { kinds, edges }
}

impl StageGraph {
    fn render(&self, format: DagFormat) -> String {
        let mut out = String::new();
        match format {
            DagFormat::Mermaid => {
                out.push_str("flowchart TD\n");
                for (i, (kind, n)) in self.kinds.iter().enumerate() {
                    out.push_str(&format!("    s{i}[\"{kind} ({n})\"]\n"));
                }
                for (from, to) in &self.edges {
                    out.push_str(&format!("    s{from} --> s{to}\n"));
                }
            }
            DagFormat::Dot => {
                out.push_str("digraph stages {\n");
                for (i, (kind, n)) in self.kinds.iter().enumerate() {
                    out.push_str(&format!("    s{i} [label=\"{kind} ({n})\"];\n"));
                }
                for (from, to) in &self.edges {
                    out.push_str(&format!("    s{from} -> s{to};\n"));
                }
                out.push_str("}\n");
            }
        }
        out
    }
}
