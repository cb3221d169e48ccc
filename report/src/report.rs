//! The report of one pipeline and the combined report of several.

use std::collections::BTreeMap;

use crate::Error;
use crate::figure;
use crate::html;
use crate::input::{PipelineInput, Tables};
use crate::section::Section;

/// The files of a report folder: name -> bytes (`index.html`, PNG, SVG, CSV, Markdown,
/// LaTeX). Every CSV, Markdown and LaTeX file depends only on the input files.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// File name -> content.
    pub files: BTreeMap<String, Vec<u8>>,
}

impl Report {
    fn from_sections(
        title: &str,
        intro: &str,
        links: &[(String, String)],
        sections: &[Section],
    ) -> Report {
        let mut files = BTreeMap::new();
        for s in sections {
            for (name, bytes) in &s.files {
                files.insert(name.clone(), bytes.clone());
            }
        }
        files.insert(
            "index.html".to_string(),
            html::page(title, intro, links, sections).into_bytes(),
        );
        Report { files }
    }
}

/// The sections of one pipeline's report, in page order.
fn sections(t: &Tables) -> Result<Vec<Section>, Error> {
    let mut out = Vec::new();
    if !t.methods.is_empty() {
        out.push(figure::alldomains::section(&[t]));
        out.push(figure::methods::section(t));
    }
    // Each figure is drawn on a thread of its own: a rerun of a large grid redraws all
    // of them, and they do not depend on each other. The order of the sections is fixed.
    type Draw = fn(&Tables) -> Result<Option<Section>, Error>;
    let draws: [Draw; 6] = [
        figure::paired::section,
        figure::selection::section,
        figure::retrain::section,
        figure::heatmap::section,
        figure::variation::section,
        figure::theorem::section,
    ];
    let drawn: Vec<Result<Option<Section>, Error>> = std::thread::scope(|s| {
        let handles: Vec<_> = draws.iter().map(|d| s.spawn(move || d(t))).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    for d in drawn {
        out.extend(d?);
    }
    Ok(out)
}

/// `results/<name>/report/` of one pipeline: every figure its files allow.
pub fn pipeline_report(p: &PipelineInput) -> Result<Report, Error> {
    let t = Tables::read(p)?;
    let n = p
        .trajectories
        .map(|n| format!(", {n} trajectories"))
        .unwrap_or_default();
    Ok(Report::from_sections(
        &format!("flow report: {}", p.name),
        &crate::section::esc(&format!(
            "Pipeline {} ({}{n}). Every figure's numbers are in the CSV file beside it.",
            p.name, p.domain
        )),
        &[],
        &sections(&t)?,
    ))
}

/// The combined report of several pipelines: Table alldomains over all of them and, where
/// pipelines of one domain differ in size, the dataset-size figure. `links` are
/// (href, label) pairs to each pipeline's own page.
pub fn combined_report(ps: &[PipelineInput], links: &[(String, String)]) -> Result<Report, Error> {
    let tables = ps.iter().map(Tables::read).collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&Tables> = tables.iter().filter(|t| !t.methods.is_empty()).collect();
    let mut sections = Vec::new();
    if !refs.is_empty() {
        sections.push(figure::alldomains::section(&refs));
    }
    sections.extend(figure::size::sections(&refs)?);
    let names: Vec<&str> = ps.iter().map(|p| p.name.as_str()).collect();
    Ok(Report::from_sections(
        "flow report: all pipelines",
        &crate::section::esc(&format!("Pipelines: {}.", names.join(", "))),
        links,
        &sections,
    ))
}
