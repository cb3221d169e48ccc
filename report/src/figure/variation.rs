//! Variation (the paper's Figure 1 and A.1): per AH pair, the spread across RRS splits of
//! its OPE estimates and of its true values.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::Tables;
use crate::plot::{self, Chart, Mark, extent, padded, text};
use crate::section::{Section, csv_text};
use crate::stats::{Summary, cell};

struct Boxes {
    title: String,
    algos: Vec<String>,
    /// Per AH, in plot order: its algorithm's index and the two summaries.
    ahs: Vec<(usize, Summary, Summary)>,
}

impl Boxes {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        pick: impl Fn(&(usize, Summary, Summary)) -> Summary,
        y_desc: &str,
        x_desc: &str,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.ahs.len();
        let (lo, hi) = extent(self.ahs.iter().flat_map(|a| {
            let s = pick(a);
            [s.min, s.max]
        }));
        let yr = padded(lo, hi);
        let yfmt = plot::ticks(&yr);
        let xfmt = |x: &f64| plot::rank(n, *x);
        let mut c = ChartBuilder::on(area)
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(-0.5..(n as f64 - 0.5), yr)?;
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(n + 1)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        let w = 0.35;
        for (i, a) in self.ahs.iter().enumerate() {
            let s = pick(a);
            let col = plot::colour(a.0);
            let x = i as f64;
            c.draw_series([PathElement::new(
                [(x, s.min), (x, s.max)],
                col.stroke_width(1),
            )])?;
            c.draw_series([
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], col.mix(0.45).filled()),
                Rectangle::new([(x - w, s.q1), (x + w, s.q3)], col.stroke_width(1)),
            ])?;
            c.draw_series([PathElement::new(
                [(x - w, s.median), (x + w, s.median)],
                BLACK.stroke_width(2),
            )])?;
        }
        Ok(())
    }
}

impl Chart for Boxes {
    fn size(&self) -> (u32, u32) {
        ((260 + 24 * self.ahs.len() as u32).clamp(900, 2400), 960)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let items: Vec<(Mark, String)> = self
            .algos
            .iter()
            .enumerate()
            .map(|(i, a)| (Mark::Patch(plot::colour(i)), a.clone()))
            .collect();
        let area = plot::with_legend(root, &items)?;
        let area = area.titled(&self.title, text(plot::TITLE))?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        let x =
            "AH pairs ranked by true value trained on all data (1 = worst; names in variation.csv)";
        self.panel(&top, |a| a.1, "(a) OPE estimate on the validation half", x)?;
        self.panel(&bottom, |a| a.2, "(b) true value of the policy", x)?;
        Ok(())
    }
}

/// The figure, or `None` when no AH has RRS trainings.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    // Per pair: its RRS estimates and true values, and its true value on all data.
    let mut list: Vec<(&str, &str, Summary, Summary, f64)> = t
        .scores
        .iter()
        .filter_map(|p| {
            let e = Summary::of(&p.rrs_estimates)?;
            let v = Summary::of(&p.rrs_true)?;
            Some((
                p.ah.as_str(),
                p.algo.as_str(),
                e,
                v,
                p.all_true.unwrap_or(v.mean),
            ))
        })
        .collect();
    if list.is_empty() {
        return Ok(None);
    }
    list.sort_by(|a, b| a.4.total_cmp(&b.4).then(a.0.cmp(b.0)));
    let algos = t.algos();
    let mut ahs = Vec::new();
    let mut rows = Vec::new();
    for (rank, (ah, algo, e, v, all)) in list.iter().enumerate() {
        let ai = algos.iter().position(|a| a == algo).unwrap_or_default();
        ahs.push((ai, *e, *v));
        for (measure, s) in [("estimate", e), ("true_value", v)] {
            rows.push(vec![
                (rank + 1).to_string(),
                ah.to_string(),
                algo.to_string(),
                cell(Some(*all)),
                measure.to_string(),
                s.n.to_string(),
                cell(Some(s.mean)),
                cell(s.sd),
                cell(Some(s.min)),
                cell(Some(s.q1)),
                cell(Some(s.median)),
                cell(Some(s.q3)),
                cell(Some(s.max)),
            ]);
        }
    }
    let mut files = plot::render(
        &Boxes {
            title: format!("Variation across RRS splits ({})", t.name),
            algos,
            ahs,
        },
        "variation",
    )?;
    files.push((
        "variation.csv".to_string(),
        csv_text(
            &[
                "rank",
                "ah",
                "algo",
                "true_value_all",
                "measure",
                "n",
                "mean",
                "sd",
                "min",
                "q1",
                "median",
                "q3",
                "max",
            ],
            &rows,
        )
        .into_bytes(),
    ));
    Ok(Some(Section {
        title: "Variation across splits (Figure 1)".to_string(),
        caption: "For each AH pair, its trainings on every RRS half (each split and its swap): \
                  (a) the spread of its OPE estimates on the matching validation half, (b) the \
                  spread of the trained policies' true values. Box: quartiles, line: median, \
                  whiskers: smallest and largest; colour: algorithm."
            .to_string(),
        image: Some("variation.png".to_string()),
        table: None,
        files,
    }))
}
