//! Retrain benefit (the paper's Figure 2 (b)): each AH pair's true value trained on half the
//! data (the mean over the `rrs-*/train` and `rrs-*/valid` trainings of `scores.csv`)
//! against trained on all of it (the `all` row).

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, Mark, extent, padded, text};
use crate::section::{Section, csv_text};
use crate::stats::{Summary, cell};

/// One AH pair: its algorithm, the half-data mean and 95% interval, the all-data value.
struct Point {
    algo: usize,
    half: f64,
    low: f64,
    high: f64,
    full: f64,
}

struct Scatter {
    title: String,
    algos: Vec<String>,
    points: Vec<Point>,
}

impl Chart for Scatter {
    fn size(&self) -> (u32, u32) {
        (900, 820)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let grey = RGBColor(120, 120, 120);
        let mut items: Vec<(Mark, String)> = self
            .algos
            .iter()
            .enumerate()
            .map(|(i, a)| (Mark::Dot(plot::colour(i)), a.clone()))
            .collect();
        items.push((Mark::Dashed(grey), "equal value (y = x)".to_string()));
        let area = plot::with_legend(root, &items)?;
        let (lo, hi) = extent(self.points.iter().flat_map(|p| [p.low, p.high, p.full]));
        let r = padded(lo, hi);
        let fmt = plot::ticks(&r);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, text(plot::TITLE))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(r.clone(), r.clone())?;
        chart
            .configure_mesh()
            .x_desc("true value trained on 50% (mean over RRS halves, 95% CI)")
            .y_desc("true value trained on 100% of the data")
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        chart.draw_series(DashedLineSeries::new(
            [(r.start, r.start), (r.end, r.end)],
            8,
            5,
            grey.stroke_width(2),
        ))?;
        for p in &self.points {
            let c = plot::colour(p.algo);
            chart.draw_series([PathElement::new(
                [(p.low, p.full), (p.high, p.full)],
                c.stroke_width(2),
            )])?;
            chart.draw_series([Circle::new((p.half, p.full), 6, c.filled())])?;
        }
        Ok(())
    }
}

/// The figure, or `None` when no AH has both half- and all-data true values.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    // Per pair, in scores.csv order: its half-data true values and all-data true value.
    let algos = t.algos();
    let mut points = Vec::new();
    let mut rows = Vec::new();
    for p in &t.scores {
        let (ah, algo) = (&p.ah, p.algo.as_str());
        let (Some(s), Some(full)) = (Summary::of(&p.rrs_true), &p.all_true) else {
            continue;
        };
        let se = s.se();
        let (low, high) = match se {
            Some(se) => (s.mean - 1.96 * se, s.mean + 1.96 * se),
            None => (s.mean, s.mean),
        };
        let ai = algos.iter().position(|a| a == algo).unwrap_or_default();
        rows.push(vec![
            ah.clone(),
            algo.to_string(),
            s.n.to_string(),
            cell(Some(s.mean)),
            cell(se),
            cell(Some(low)),
            cell(Some(high)),
            cell(Some(*full)),
            cell(Some(full - s.mean)),
        ]);
        points.push(Point {
            algo: ai,
            half: s.mean,
            low,
            high,
            full: *full,
        });
    }
    if points.is_empty() {
        return Ok(None);
    }
    let better = rows
        .iter()
        .zip(&points)
        .filter(|(_, p)| p.full > p.half)
        .count();
    let mut files = plot::render(
        &Scatter {
            title: format!("Retrain benefit: {}", t.name),
            algos,
            points,
        },
        "retrain",
    )?;
    files.push((
        "retrain.csv".to_string(),
        csv_text(
            &[
                "ah",
                "algo",
                "half_trainings",
                "half_mean",
                "half_se",
                "half_ci_low",
                "half_ci_high",
                "full",
                "gain",
            ],
            &rows,
        )
        .into_bytes(),
    ));
    Ok(Some(Section {
        title: "Retrain benefit (Figure 2b)".to_string(),
        caption: format!(
            "Each AH pair's true value when trained on 50% of the data (the mean over every \
             RRS training half, with a 95% confidence interval) against trained on 100%. \
             Points above the dashed line gain from retraining on all data: {better} of {}.",
            rows.len()
        ),
        image: Some("retrain.png".to_string()),
        table: None,
        files,
    }))
}
