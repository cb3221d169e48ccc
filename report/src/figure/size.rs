//! Dataset size (the paper's Figure 3 (b)): the deployed value of each method against the
//! number of trajectories N, over pipelines of one domain that differ in N.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, Mark, extent, padded, text};
use crate::section::{Section, csv_text};
use crate::stats::cell;

/// A method's points: (N, value, se).
struct Line {
    selector: String,
    points: Vec<(f64, f64, Option<f64>)>,
}

struct Size {
    title: String,
    ns: Vec<usize>,
    lines: Vec<Line>,
}

impl Chart for Size {
    fn size(&self) -> (u32, u32) {
        (1000, 680)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let items: Vec<(Mark, String)> = self
            .lines
            .iter()
            .enumerate()
            .map(|(i, l)| (Mark::Line(plot::colour(i)), l.selector.clone()))
            .collect();
        let area = plot::with_legend(root, &items)?;
        let (lo, hi) = extent(self.lines.iter().flat_map(|l| {
            l.points.iter().flat_map(|&(_, v, se)| {
                [v - 1.96 * se.unwrap_or(0.0), v + 1.96 * se.unwrap_or(0.0)]
            })
        }));
        let yr = padded(lo, hi);
        let yfmt = plot::ticks(&yr);
        let names: Vec<String> = self.ns.iter().map(|n| format!("N = {n}")).collect();
        let xfmt = |x: &f64| plot::category(&names, *x);
        let k = self.ns.len();
        let mut c = ChartBuilder::on(&area)
            .caption(&self.title, text(plot::TITLE))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5..(k as f64 - 0.5), yr)?;
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(k + 1)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc("number of trajectories N (evenly spaced)")
            .y_desc("true value of the deployed policy")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        let ns = &self.ns;
        let at = |n: f64| ns.iter().position(|&m| m as f64 == n).unwrap_or_default() as f64;
        for (i, l) in self.lines.iter().enumerate() {
            let col = plot::colour(i);
            // Methods at one N are spread a little sideways so their bars do not overlap.
            let shift = 0.025 * (i as f64 - (self.lines.len() as f64 - 1.0) / 2.0);
            let pts: Vec<(f64, f64)> = l
                .points
                .iter()
                .map(|&(n, v, _)| (at(n) + shift, v))
                .collect();
            c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?;
            c.draw_series(pts.iter().map(|&p| Circle::new(p, 5, col.filled())))?;
            for &(n, v, se) in &l.points {
                if let Some(se) = se {
                    c.draw_series([PathElement::new(
                        [
                            (at(n) + shift, v - 1.96 * se),
                            (at(n) + shift, v + 1.96 * se),
                        ],
                        col.stroke_width(1),
                    )])?;
                }
            }
        }
        Ok(())
    }
}

/// One figure per domain whose pipelines differ in N.
pub(crate) fn sections(tables: &[&Tables]) -> Result<Vec<Section>, Error> {
    let mut domains: Vec<&str> = tables.iter().map(|t| t.domain.as_str()).collect();
    domains.dedup();
    domains.sort_unstable();
    domains.dedup();
    let mut out = Vec::new();
    for domain in domains {
        let mut group: Vec<&Tables> = tables
            .iter()
            .copied()
            .filter(|t| t.domain == domain && t.trajectories.is_some())
            .collect();
        group.sort_by_key(|t| (t.trajectories, t.name.clone()));
        let mut ns: Vec<usize> = group.iter().filter_map(|t| t.trajectories).collect();
        ns.dedup();
        if ns.len() < 2 {
            continue;
        }
        // Selectors in the first pipeline's order, then any others.
        let mut selectors: Vec<String> = Vec::new();
        for t in &group {
            for s in t.selectors() {
                if !selectors.iter().any(|x| x == s) {
                    selectors.push(s.to_string());
                }
            }
        }
        let mut rows = Vec::new();
        let mut lines = Vec::new();
        for s in selectors {
            let mut points = Vec::new();
            for t in &group {
                let Some(m) = t.method(&s) else { continue };
                let (v, se, source) = match (m.resampled_mean, m.deployed_mean) {
                    (Some(v), _) => (v, m.resampled_se, "resampled"),
                    (None, Some(v)) => (v, None, "deployed"),
                    (None, None) => continue,
                };
                let n = t.trajectories.unwrap_or_default();
                rows.push(vec![
                    domain.to_string(),
                    t.name.clone(),
                    n.to_string(),
                    s.clone(),
                    cell(Some(v)),
                    cell(se),
                    source.to_string(),
                ]);
                points.push((n as f64, v, se));
            }
            if !points.is_empty() {
                lines.push(Line {
                    selector: s,
                    points,
                });
            }
        }
        let stem = format!("dataset_size_{domain}");
        let mut files = plot::render(
            &Size {
                title: format!("Dataset size: {domain}"),
                ns,
                lines,
            },
            &stem,
        )?;
        files.push((
            format!("{stem}.csv"),
            csv_text(
                &[
                    "domain",
                    "pipeline",
                    "trajectories",
                    "selector",
                    "value",
                    "se",
                    "source",
                ],
                &rows,
            )
            .into_bytes(),
        ));
        out.push(Section {
            title: format!("Dataset size: {domain} (Figure 3b)"),
            caption: "The mean true value of each method's deployed policy over the figure \
                      procedure's draws (± 1.96 se), against the dataset's number of \
                      trajectories. The oracle (no draws): its deployed value."
                .to_string(),
            image: Some(format!("{stem}.png")),
            table: None,
            files,
        });
    }
    Ok(out)
}
