//! Theorem 1: how often one split, and K splits, fail to select the optimal AH pair. On the
//! chain MDP (the theorem's example) the paper's 0.246 for one split is drawn beside them;
//! on any other domain that number means nothing and is left out, and the caption says so.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, Mark, text};
use crate::section::{Section, csv_text};
use crate::stats::cell;

/// The paper's failure probability of a single split on its chain example.
pub(crate) const BOUND: f64 = 0.246;

/// The domain the paper's [`BOUND`] is computed for (as `PipelineInput::domain` names it).
const CHAIN: &str = "chain";

/// One selector: its number of splits, failure rate and 1 - P(best) with its se.
struct Row {
    k: u32,
    split_failure: Option<f64>,
    miss: Option<f64>,
    miss_se: Option<f64>,
}

struct Failure {
    title: String,
    rows: Vec<Row>,
    /// Whether the paper's one-split probability is drawn (the chain only).
    bound: bool,
}

impl Chart for Failure {
    fn size(&self) -> (u32, u32) {
        (900, 620)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let red = RGBColor(214, 39, 40);
        let (c1, c2) = (plot::colour(1), plot::colour(0));
        let mut items = vec![
            (Mark::Line(c1), "split failure rate".to_string()),
            (
                Mark::Line(c2),
                "1 − P(best AH chosen), ±1.96 se".to_string(),
            ),
        ];
        if self.bound {
            items.push((
                Mark::Dashed(red),
                format!("Theorem 1: one split fails with {BOUND}"),
            ));
        }
        let floor = if self.bound { BOUND } else { 0.0 };
        let area = plot::with_legend(root, &items)?;
        let kmax = self.rows.iter().map(|r| r.k).max().unwrap_or(1).max(2);
        let ymax = self
            .rows
            .iter()
            .flat_map(|r| {
                [
                    r.split_failure,
                    r.miss.map(|m| m + 1.96 * r.miss_se.unwrap_or(0.0)),
                ]
            })
            .flatten()
            .fold(floor, f64::max)
            .max(0.01)
            * 1.15;
        let ks: Vec<u32> = self.rows.iter().map(|r| r.k).collect();
        let xfmt = |x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && ks.contains(&(i as u32)) {
                format!("{i}")
            } else {
                String::new()
            }
        };
        let yr = 0.0..ymax.min(1.05);
        let yfmt = plot::ticks(&yr);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, text(plot::TITLE))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.5..(kmax as f64 + 0.5), yr)?;
        chart
            .configure_mesh()
            .x_labels(kmax as usize + 1)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc("number of RRS splits K (K = 1: one split)")
            .y_desc("failure rate")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        if self.bound {
            chart.draw_series(DashedLineSeries::new(
                [(0.5, BOUND), (kmax as f64 + 0.5, BOUND)],
                10,
                6,
                red.stroke_width(2),
            ))?;
        }
        let sf: Vec<(f64, f64)> = self
            .rows
            .iter()
            .filter_map(|r| r.split_failure.map(|v| (f64::from(r.k), v)))
            .collect();
        chart.draw_series(LineSeries::new(sf.clone(), c1.stroke_width(3)))?;
        chart.draw_series(sf.iter().map(|&p| Circle::new(p, 7, c1.filled())))?;
        let miss: Vec<(f64, f64)> = self
            .rows
            .iter()
            .filter_map(|r| r.miss.map(|v| (f64::from(r.k), v)))
            .collect();
        chart.draw_series(LineSeries::new(miss.clone(), c2.stroke_width(3)))?;
        for r in &self.rows {
            if let (Some(m), Some(se)) = (r.miss, r.miss_se) {
                let x = f64::from(r.k) + 0.04;
                chart.draw_series([PathElement::new(
                    [(x, m - 1.96 * se), (x, m + 1.96 * se)],
                    c2.stroke_width(2),
                )])?;
            }
        }
        chart.draw_series(miss.iter().map(|&p| Circle::new(p, 6, c2.filled())))?;
        Ok(())
    }
}

/// The figure, for a pipeline whose `methods.csv` reports split failure rates; the paper's
/// one-split probability only on the chain.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    if t.methods.iter().all(|m| m.split_failure.is_none()) {
        return Ok(None);
    }
    let bound = t.domain == CHAIN;
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for m in &t.methods {
        let k = if m.selector == "one-split" {
            1
        } else if let Some(k) = m.selector.strip_prefix("rrs-").and_then(|k| k.parse().ok()) {
            k
        } else {
            continue;
        };
        let miss = m.p_best.map(|p| 1.0 - p);
        csv_rows.push(vec![
            m.selector.clone(),
            k.to_string(),
            cell(m.split_failure),
            cell(miss),
            cell(m.p_best_se),
            cell(bound.then_some(BOUND)),
        ]);
        rows.push(Row {
            k,
            split_failure: m.split_failure,
            miss,
            miss_se: m.p_best_se,
        });
    }
    // One split is drawn at K = 1 once, from `one-split`, not again from `rrs-1`.
    let mut seen = Vec::new();
    rows.retain(|r| {
        let fresh = !seen.contains(&r.k);
        seen.push(r.k);
        fresh
    });
    if rows.is_empty() {
        return Ok(None);
    }
    let mut files = plot::render(
        &Failure {
            title: format!("Theorem 1: one split against K splits ({})", t.name),
            rows,
            bound,
        },
        "theorem1",
    )?;
    files.push((
        "theorem1.csv".to_string(),
        csv_text(
            &[
                "selector",
                "k",
                "split_failure",
                "one_minus_p_best",
                "p_best_se",
                "theorem_one_split",
            ],
            &csv_rows,
        )
        .into_bytes(),
    ));
    Ok(Some(Section {
        title: "Theorem 1: failure rate of one split against K splits".to_string(),
        caption: caption(&t.domain, bound),
        image: Some("theorem1.png".to_string()),
        table: None,
        files,
    }))
}

/// What the figure shows on `domain`; the paper's number is named only where it is drawn.
fn caption(domain: &str, bound: bool) -> String {
    let on = if domain == CHAIN {
        "the chain MDP"
    } else {
        domain
    };
    let what = format!(
        "On {on}, how often selecting with one train/validation split (K = 1) or with K \
         RRS splits misses the best AH pair: the split failure rate (no drawn split holds a \
         best-return trajectory on both halves) and 1 − P(best) over the figure procedure's \
         draws."
    );
    if bound {
        format!(
            "{what} The dashed line is the paper's failure probability {BOUND} of a single \
             50/50 split of Theorem 1's dataset: 200 chain episodes of which exactly 3 are \
             optimal."
        )
    } else {
        format!(
            "{what} The paper's {BOUND} of Theorem 1 holds for its chain MDP only and is not \
             drawn here."
        )
    }
}

#[cfg(test)]
mod tests {
    use super::caption;

    #[test]
    fn the_papers_number_is_named_only_on_the_chain() {
        assert!(caption("chain", true).contains("dashed line"));
        let sepsis = caption("sepsis-pomdp", false);
        assert!(sepsis.starts_with("On sepsis-pomdp,"), "{sepsis}");
        assert!(!sepsis.contains("dashed"), "{sepsis}");
        assert!(!sepsis.contains("On the chain"), "{sepsis}");
    }
}
