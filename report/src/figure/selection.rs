//! Selection comparison (the paper's Figure 2 (a)): for each method, the distribution over
//! the figure procedure's draws (and replicates) of the true value of the policy it deploys.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, Mark, category, extent, padded, text};
use crate::section::{Section, csv_text};
use crate::stats::{Summary, cell};

/// One box per selector.
struct Boxes {
    title: String,
    names: Vec<String>,
    stats: Vec<Summary>,
    oracle: Option<f64>,
}

impl Chart for Boxes {
    fn size(&self) -> (u32, u32) {
        (200 + 110 * self.names.len() as u32, 620)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.names.len();
        let (lo, hi) = extent(
            self.stats
                .iter()
                .flat_map(|s| [s.min, s.max])
                .chain(self.oracle),
        );
        let grey = RGBColor(120, 120, 120);
        let mut items = vec![(Mark::Dot(BLACK), "mean".to_string())];
        if self.oracle.is_some() {
            items.push((
                Mark::Dashed(grey),
                "oracle (best AH retrained on all data)".to_string(),
            ));
        }
        let area = plot::with_legend(root, &items)?;
        let yr = padded(lo, hi);
        let yfmt = plot::ticks(&yr);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, text(plot::TITLE))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), yr)?;
        let names = &self.names;
        let fmt = |x: &f64| category(names, *x);
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&fmt)
            .y_label_formatter(&yfmt)
            .x_desc("selection method")
            .y_desc("true value of the deployed policy")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        if let Some(o) = self.oracle {
            chart.draw_series(DashedLineSeries::new(
                [(-0.5, o), (n as f64 - 0.5, o)],
                8,
                5,
                grey.stroke_width(2),
            ))?;
        }
        let w = 0.3;
        for (i, s) in self.stats.iter().enumerate() {
            let x = i as f64;
            let c = plot::colour(i);
            chart.draw_series([
                PathElement::new([(x, s.min), (x, s.q1)], BLACK.stroke_width(1)),
                PathElement::new([(x, s.q3), (x, s.max)], BLACK.stroke_width(1)),
                PathElement::new(
                    [(x - w / 2.0, s.min), (x + w / 2.0, s.min)],
                    BLACK.stroke_width(1),
                ),
                PathElement::new(
                    [(x - w / 2.0, s.max), (x + w / 2.0, s.max)],
                    BLACK.stroke_width(1),
                ),
            ])?;
            chart.draw_series([
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], c.mix(0.35).filled()),
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], c.stroke_width(2)),
            ])?;
            chart.draw_series([PathElement::new(
                [(x - w, s.median), (x + w, s.median)],
                c.stroke_width(3),
            )])?;
        }
        chart.draw_series(
            self.stats
                .iter()
                .enumerate()
                .map(|(i, s)| Circle::new((i as f64, s.mean), 6, BLACK.filled())),
        )?;
        Ok(())
    }
}

/// The figure, or `None` without draws.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    if t.draws.is_empty() {
        return Ok(None);
    }
    // Pipeline order, then any selector only draws.csv names.
    let mut names: Vec<String> = t.selectors().iter().map(|s| s.to_string()).collect();
    for d in &t.draws {
        if !names.contains(&d.selector) {
            names.push(d.selector.clone());
        }
    }
    let mut kept = Vec::new();
    let mut stats = Vec::new();
    let mut rows = Vec::new();
    for name in names {
        let (values, best): (Vec<f64>, Vec<f64>) = t
            .draws
            .iter()
            .filter(|d| d.selector == name)
            .map(|d| (d.true_value, f64::from(d.best)))
            .unzip();
        let Some(s) = Summary::of(&values) else {
            continue;
        };
        let replicates = {
            let mut r: Vec<usize> = t
                .draws
                .iter()
                .filter(|d| d.selector == name)
                .map(|d| d.replicate)
                .collect();
            r.sort_unstable();
            r.dedup();
            r.len()
        };
        rows.push(vec![
            name.clone(),
            replicates.to_string(),
            s.n.to_string(),
            cell(Some(s.mean)),
            cell(s.se()),
            cell(Some(s.min)),
            cell(Some(s.q1)),
            cell(Some(s.median)),
            cell(Some(s.q3)),
            cell(Some(s.max)),
            cell(crate::stats::mean(&best)),
        ]);
        kept.push(name);
        stats.push(s);
    }
    let oracle = t.method("oracle").and_then(|m| m.deployed_mean);
    let mut files = plot::render(
        &Boxes {
            title: format!("Selection comparison: {}", t.name),
            names: kept,
            stats,
            oracle,
        },
        "selection",
    )?;
    let mut header = vec![
        "selector",
        "replicates",
        "draws",
        "mean",
        "se",
        "min",
        "q1",
        "median",
        "q3",
        "max",
        "p_best",
    ];
    let mut csv_rows = rows;
    if let Some(o) = oracle {
        header.push("oracle_deployed");
        for r in &mut csv_rows {
            r.push(cell(Some(o)));
        }
    }
    files.push((
        "selection.csv".to_string(),
        csv_text(&header, &csv_rows).into_bytes(),
    ));
    Ok(Some(Section {
        title: "Selection comparison (Figure 2a)".to_string(),
        caption: "For each method, the true value of the policy it deploys over the figure \
                  procedure's draws (and replicates): box from the first to the third quartile, \
                  thick line at the median, whiskers to the smallest and largest draw, black dot \
                  at the mean. The dashed line is the oracle's deployed value."
            .to_string(),
        image: Some("selection.png".to_string()),
        table: None,
        files,
    }))
}
