use super::{Failure, Outcome, emit, load_pipeline};
use crate::cli::{DagArgs, DagFormat};

/// `flow dag`: the task graph as Graphviz or Mermaid text.
pub fn dag(a: DagArgs) -> Outcome {
    let pipeline = load_pipeline(&a.pipeline)?;
    let expanded = pipeline.expand().map_err(|e| Failure::Other(e.into()))?;
    match a.format {
        DagFormat::Dot => emit(&expanded.dag.to_dot()),
        DagFormat::Mermaid => emit(&expanded.dag.to_mermaid()),
    }
    Ok(crate::exit_code::OK)
}
