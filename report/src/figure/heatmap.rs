//! Number of splits (the paper's Figure 3 (a)): how often RRS with K splits picks each AH
//! pair over the figure procedure's draws, AH pairs ordered by true value.
//!
//! With several replicates the counts are pooled and an AH's true value is its mean over
//! replicates.

use std::collections::BTreeMap;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, extent, padded, text};
use crate::section::{Section, csv_text};
use crate::stats::cell;

struct Heat {
    title: String,
    ks: Vec<usize>,
    /// True value per AH rank.
    values: Vec<f64>,
    /// `freq[k][rank]`.
    freq: Vec<Vec<f64>>,
}

/// White to dark blue.
fn shade(f: f64, max: f64) -> RGBColor {
    let t = if max > 0.0 {
        (f / max).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(mix(247.0, 8.0), mix(251.0, 48.0), mix(255.0, 107.0))
}

impl Chart for Heat {
    fn size(&self) -> (u32, u32) {
        let w = (300 + 26 * self.values.len() as u32).clamp(900, 2400);
        (w, 360 + 70 * self.ks.len() as u32)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.values.len();
        let (w, h) = root.dim_in_pixel();
        let root = root.titled(&self.title, text(plot::TITLE))?;
        let (left, bar) = root.split_horizontally(w - 130);
        let top_h = (h as f64 * 0.35) as u32;
        let (top, bottom) = left.split_vertically(top_h);
        let xfmt = |x: &f64| plot::rank(n, *x);
        let xr = -0.5..(n as f64 - 0.5);

        // The AHs' true values, rank by rank.
        let (lo, hi) = extent(self.values.iter().copied());
        let yr = padded(lo, hi);
        let yfmt = plot::ticks(&yr);
        let mut c = ChartBuilder::on(&top)
            .margin(10)
            .x_label_area_size(10)
            .y_label_area_size(90)
            .build_cartesian_2d(xr.clone(), yr)?;
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_labels(4)
            .y_label_formatter(&yfmt)
            .y_desc("true value")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        let col = plot::colour(0);
        c.draw_series(LineSeries::new(
            self.values.iter().enumerate().map(|(i, &v)| (i as f64, v)),
            col.stroke_width(2),
        ))?;
        c.draw_series(
            self.values
                .iter()
                .enumerate()
                .map(|(i, &v)| Circle::new((i as f64, v), 4, col.filled())),
        )?;

        // The heat map: one row per K.
        let nk = self.ks.len();
        let names: Vec<String> = self.ks.iter().map(|k| format!("K = {k}")).collect();
        let yfmt = |y: &f64| plot::category(&names, *y);
        let max = self.freq.iter().flatten().fold(0.0f64, |a, &b| a.max(b));
        let mut c = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(55)
            .y_label_area_size(90)
            .build_cartesian_2d(xr, -0.5..(nk as f64 - 0.5))?;
        c.configure_mesh()
            .disable_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&xfmt)
            .y_labels(nk + 1)
            .y_label_formatter(&yfmt)
            .x_desc("AH pairs ranked by true value (1 = worst)")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        for (ki, row) in self.freq.iter().enumerate() {
            c.draw_series(row.iter().enumerate().map(|(i, &f)| {
                let (x, y) = (i as f64, ki as f64);
                Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    shade(f, max).filled(),
                )
            }))?;
        }

        // The colour scale.
        let (_, bar_bottom) = bar.split_vertically(top_h);
        let mut c = ChartBuilder::on(&bar_bottom)
            .margin(10)
            .margin_left(20)
            .x_label_area_size(55)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..1.0, 0.0..max.max(1e-9))?;
        let ffmt = plot::ticks(&(0.0..max));
        c.configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(5)
            .y_label_formatter(&ffmt)
            .y_desc("share of draws")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::TICK))
            .draw()?;
        let steps = 50;
        c.draw_series((0..steps).map(|i| {
            let a = max * i as f64 / steps as f64;
            let b = max * (i + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, a), (1.0, b)], shade((a + b) / 2.0, max).filled())
        }))?;
        Ok(())
    }
}

/// The figure, or `None` without `heatmap.csv`.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    if t.heatmap.is_empty() {
        return Ok(None);
    }
    let mut ks: Vec<usize> = t.heatmap.iter().map(|r| r.k).collect();
    ks.sort_unstable();
    ks.dedup();
    let mut reps: Vec<usize> = t.heatmap.iter().map(|r| r.replicate).collect();
    reps.sort_unstable();
    reps.dedup();
    // AH -> sum of true values over replicates and the replicates seen (from K's first row).
    let mut truth: BTreeMap<&str, (f64, u32)> = BTreeMap::new();
    let mut counts: BTreeMap<(usize, &str), (usize, usize)> = BTreeMap::new();
    for r in &t.heatmap {
        if r.k == ks[0] {
            let e = truth.entry(r.ah.as_str()).or_insert((0.0, 0));
            e.0 += r.true_value;
            e.1 += 1;
        }
        let e = counts.entry((r.k, r.ah.as_str())).or_insert((0, 0));
        e.0 += r.count;
        e.1 += r.draws;
    }
    let mut ahs: Vec<(&str, f64)> = truth
        .iter()
        .map(|(a, (s, n))| (*a, s / f64::from(*n)))
        .collect();
    ahs.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(b.0)));
    let mut rows = Vec::new();
    let mut freq = Vec::new();
    for &k in &ks {
        let mut fr = Vec::new();
        for (rank, (ah, v)) in ahs.iter().enumerate() {
            let (c, d) = counts.get(&(k, *ah)).copied().unwrap_or((0, 0));
            let f = if d > 0 { c as f64 / d as f64 } else { 0.0 };
            fr.push(f);
            rows.push(vec![
                k.to_string(),
                (rank + 1).to_string(),
                ah.to_string(),
                cell(Some(*v)),
                c.to_string(),
                d.to_string(),
                cell(Some(f)),
            ]);
        }
        freq.push(fr);
    }
    let mut files = plot::render(
        &Heat {
            title: format!(
                "Number of splits K: how often RRS picks each AH ({})",
                t.name
            ),
            ks,
            values: ahs.iter().map(|a| a.1).collect(),
            freq,
        },
        "heatmap",
    )?;
    files.push((
        "heatmap.csv".to_string(),
        csv_text(
            &[
                "k",
                "rank",
                "ah",
                "true_value",
                "count",
                "draws",
                "frequency",
            ],
            &rows,
        )
        .into_bytes(),
    ));
    let pooled = if reps.len() > 1 {
        format!(" Counts pooled over {} replicates.", reps.len())
    } else {
        String::new()
    };
    Ok(Some(Section {
        title: "Number of splits (Figure 3a)".to_string(),
        caption: format!(
            "How often SSR-RRS with K splits chooses each AH pair over the figure procedure's \
             draws (darker: more often); AH pairs ranked by true value, worst on the left, \
             the upper panel giving each one's true value trained on all data. With more \
             splits the choice moves to the better pairs.{pooled}"
        ),
        image: Some("heatmap.png".to_string()),
        table: None,
        files,
    }))
}
