//! Paired differences over replicates (issue 24): a forest plot of `paired.csv`, each
//! `rrs-K` method minus every other method but the oracle, paired by replicate, with its
//! Student-t 95% interval, and the same rows as a table.
//!
//! One horizontal interval per comparison, grouped by method (every `rrs-5 - X` together,
//! in the order of `paired.csv`), the mean difference as a point, filled when the interval
//! excludes 0 and hollow when it holds 0; a dashed vertical line at 0. The caption counts
//! the comparisons: at 95% each, about 0.05 of them would exclude 0 by chance alone.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;
use crate::input::{PairedRow, Tables};
use crate::plot::{self, Chart, Mark, category, extent, padded, text};
use crate::section::{Section, csv_text, esc, html_table};
use crate::stats::{cell, show};

/// One row of the plot: a comparison and its group (the method's index, its colour), or
/// `None` for the empty row between two methods' groups.
type Slot<'a> = Option<(&'a PairedRow, usize)>;

/// The forest plot.
struct Forest<'a> {
    title: String,
    /// Top to bottom.
    slots: Vec<Slot<'a>>,
}

/// `method - baseline`.
fn label(p: &PairedRow) -> String {
    format!("{} - {}", p.method, p.baseline)
}

/// The 95% interval, when both ends are finite.
fn interval(p: &PairedRow) -> Option<(f64, f64)> {
    match (p.ci_low, p.ci_high) {
        (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() => Some((lo, hi)),
        _ => None,
    }
}

/// Whether the interval excludes 0 (the rule of `summary.md`'s verdict); `None` without an
/// interval.
fn excludes_zero(p: &PairedRow) -> Option<bool> {
    interval(p).map(|(lo, hi)| lo > 0.0 || hi < 0.0)
}

impl Forest<'_> {
    /// The label of each y position, bottom (0) to top.
    fn names(&self) -> Vec<String> {
        self.slots
            .iter()
            .rev()
            .map(|s| s.map(|(p, _)| label(p)).unwrap_or_default())
            .collect()
    }
}

impl Chart for Forest<'_> {
    fn size(&self) -> (u32, u32) {
        (1100, (200 + 34 * self.slots.len() as u32).max(400))
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.slots.len();
        let names = self.names();
        let rows: Vec<(&PairedRow, usize, f64)> = self
            .slots
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.map(|(p, g)| (p, g, (n - 1 - i) as f64)))
            .collect();
        let (lo, hi) = extent(
            rows.iter()
                .flat_map(|(p, _, _)| [Some(p.mean_diff), p.ci_low, p.ci_high])
                .flatten()
                .chain([0.0]),
        );
        let items = vec![
            (Mark::Dot(BLACK), "95% interval excludes 0".to_string()),
            (Mark::Ring(BLACK), "95% interval holds 0".to_string()),
        ];
        let area = plot::with_legend(root, &items)?;
        let widest = names
            .iter()
            .map(|s| {
                area.estimate_text_size(s, &text(plot::TICK))
                    .map(|(w, _)| w)
                    .unwrap_or(9 * s.len() as u32)
            })
            .max()
            .unwrap_or(0);
        let xr = padded(lo, hi);
        let xfmt = plot::ticks(&xr);
        let yr = -0.5..(n as f64 - 0.5);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, text(plot::TITLE))
            .margin(20)
            .x_label_area_size(60)
            .y_label_area_size(widest + 20)
            .build_cartesian_2d(xr, yr.clone())?;
        let yfmt = |y: &f64| category(&names, *y);
        chart
            .configure_mesh()
            .disable_y_mesh()
            .x_labels(8)
            .x_label_formatter(&xfmt)
            .y_labels(n + 1)
            .y_label_formatter(&yfmt)
            .x_desc("difference of mean true value (method - baseline)")
            .label_style(text(plot::TICK))
            .axis_desc_style(text(plot::LABEL))
            .draw()?;
        let grey = RGBColor(120, 120, 120);
        chart.draw_series(DashedLineSeries::new(
            [(0.0, yr.start), (0.0, yr.end)],
            8,
            5,
            grey.stroke_width(2),
        ))?;
        let cap = 0.18;
        for &(p, g, y) in &rows {
            let c = plot::colour(g);
            if let Some((a, b)) = interval(p) {
                chart.draw_series([
                    PathElement::new([(a, y), (b, y)], c.stroke_width(3)),
                    PathElement::new([(a, y - cap), (a, y + cap)], c.stroke_width(2)),
                    PathElement::new([(b, y - cap), (b, y + cap)], c.stroke_width(2)),
                ])?;
            }
            let fill = if excludes_zero(p) == Some(true) {
                c
            } else {
                WHITE
            };
            chart.draw_series([
                Circle::new((p.mean_diff, y), 7, fill.filled()),
                Circle::new((p.mean_diff, y), 7, c.stroke_width(2)),
            ])?;
        }
        Ok(())
    }
}

/// The rows grouped by method, each group in the order of `paired.csv` and the groups in
/// the order their method first appears; with the method's group index.
fn grouped(rows: &[PairedRow]) -> Vec<(&PairedRow, usize)> {
    let mut methods: Vec<&str> = Vec::new();
    for p in rows {
        if !methods.contains(&p.method.as_str()) {
            methods.push(&p.method);
        }
    }
    methods
        .iter()
        .enumerate()
        .flat_map(|(g, m)| {
            rows.iter()
                .filter(move |p| p.method == *m)
                .map(move |p| (p, g))
        })
        .collect()
}

/// The plot's rows, top to bottom: each group, an empty row between two groups.
fn slots<'a>(rows: &[(&'a PairedRow, usize)]) -> Vec<Slot<'a>> {
    let mut out = Vec::new();
    for (i, &(p, g)) in rows.iter().enumerate() {
        if i > 0 && rows[i - 1].1 != g {
            out.push(None);
        }
        out.push(Some((p, g)));
    }
    out
}

/// The caption: replicates, comparisons, how many would exclude 0 by chance, and which do.
fn caption(rows: &[(&PairedRow, usize)]) -> String {
    let mut ns: Vec<usize> = rows.iter().map(|(p, _)| p.n).collect();
    ns.sort_unstable();
    ns.dedup();
    let reps = match ns.as_slice() {
        [n] => format!("{n} replicates"),
        _ => format!(
            "{} to {} replicates",
            ns.first().copied().unwrap_or(0),
            ns.last().copied().unwrap_or(0)
        ),
    };
    let c = rows.len();
    let list = |want: Option<bool>| {
        let names: Vec<String> = rows
            .iter()
            .filter(|(p, _)| excludes_zero(p) == want)
            .map(|(p, _)| format!("<code>{}</code>", esc(&label(p))))
            .collect();
        (names.len(), names.join(", "))
    };
    let (k, outside) = list(Some(true));
    let outside = if k == 0 { "none".to_string() } else { outside };
    let (m, none) = list(None);
    let missing = if m == 0 {
        String::new()
    } else {
        format!(" Without an interval (no spread over replicates): {none}.")
    };
    format!(
        "Each RRS-K method minus every other method but the oracle, paired by replicate over \
         {reps}: the point is the mean difference in the resampled mean true value of the \
         deployed policy, the line its Student-t 95% interval, the dashed line 0. A filled \
         point marks an interval that excludes 0, a hollow one an interval that holds it. \
         {c} comparison{s}: at 95% each, about {chance:.2} of them (0.05 × {c}) would exclude \
         0 by chance alone if no methods differed, so read a lone exclusion with care. \
         Excluding 0 ({k} of {c}): {outside}.{missing}",
        s = if c == 1 { "" } else { "s" },
        chance = c as f64 * 0.05,
    )
}

/// The table under the figure: each comparison's mean ± se and its interval.
fn table(rows: &[(&PairedRow, usize)]) -> String {
    let header: Vec<String> = [
        "method",
        "baseline",
        "replicates",
        "mean difference",
        "95% CI",
        "excludes 0",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|(p, _)| {
            let m = p.mean_diff;
            let pm = match p.se {
                Some(s) if s.is_finite() => format!("{} ± {}", show(m, m), show(s, m)),
                _ => show(m, m),
            };
            let ci = interval(p)
                .map(|(a, b)| format!("[{}, {}]", show(a, m), show(b, m)))
                .unwrap_or_default();
            let ex = match excludes_zero(p) {
                Some(true) => "yes",
                Some(false) => "no",
                None => "",
            };
            vec![
                p.method.clone(),
                p.baseline.clone(),
                p.n.to_string(),
                pm,
                ci,
                ex.to_string(),
            ]
        })
        .collect();
    html_table(&header, &body)
}

/// The CSV of every number the figure shows, its rows top to bottom.
fn csv(rows: &[(&PairedRow, usize)]) -> String {
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|(p, _)| {
            vec![
                p.method.clone(),
                p.baseline.clone(),
                p.n.to_string(),
                cell(Some(p.mean_diff)),
                cell(p.se),
                cell(p.ci_low),
                cell(p.ci_high),
                excludes_zero(p).map(|b| b.to_string()).unwrap_or_default(),
            ]
        })
        .collect();
    csv_text(
        &[
            "method",
            "baseline",
            "n",
            "mean_diff",
            "se",
            "ci_low",
            "ci_high",
            "excludes_zero",
        ],
        &body,
    )
}

/// The figure and its table, or `None` without `paired.csv` (one replicate) or without rows.
pub(crate) fn section(t: &Tables) -> Result<Option<Section>, Error> {
    if t.paired.is_empty() {
        return Ok(None);
    }
    let rows = grouped(&t.paired);
    let mut files = plot::render(
        &Forest {
            title: format!("Paired differences over replicates: {}", t.name),
            slots: slots(&rows),
        },
        "paired",
    )?;
    files.push(("paired.csv".to_string(), csv(&rows).into_bytes()));
    Ok(Some(Section {
        title: "Paired differences over replicates".to_string(),
        caption: caption(&rows),
        image: Some("paired.png".to_string()),
        table: Some(table(&rows)),
        files,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: &str, baseline: &str, mean: f64, ci: Option<(f64, f64)>) -> PairedRow {
        PairedRow {
            method: method.to_string(),
            baseline: baseline.to_string(),
            n: 3,
            mean_diff: mean,
            se: ci.map(|_| 0.125),
            ci_low: ci.map(|c| c.0),
            ci_high: ci.map(|c| c.1),
        }
    }

    fn tables(paired: Vec<PairedRow>) -> Tables {
        Tables {
            name: "demo".to_string(),
            domain: "chain".to_string(),
            trajectories: Some(200),
            columns: Vec::new(),
            scores: Vec::new(),
            methods: Vec::new(),
            draws: Vec::new(),
            heatmap: Vec::new(),
            paired,
        }
    }

    /// Two methods' comparisons, interleaved as no run writes them: one excludes 0 above,
    /// one below, one holds 0, one has no interval.
    fn four() -> Tables {
        tables(vec![
            row("rrs-5", "one-split", 0.25, Some((0.5, 1.0))),
            row("rrs-2", "one-split", -0.5, Some((-1.0, -0.25))),
            row("rrs-5", "cv-5", 0.125, Some((-0.5, 0.75))),
            row("rrs-5", "bca", 0.0, None),
        ])
    }

    fn file<'a>(s: &'a Section, name: &str) -> &'a [u8] {
        &s.files.iter().find(|(n, _)| n == name).unwrap().1
    }

    #[test]
    fn the_csv_holds_every_number_grouped_by_method() {
        let s = section(&four()).unwrap().unwrap();
        let names: Vec<&str> = s.files.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["paired.png", "paired.svg", "paired.csv"]);
        assert!(file(&s, "paired.png").starts_with(b"\x89PNG"));
        assert_eq!(s.image.as_deref(), Some("paired.png"));
        let csv = String::from_utf8(file(&s, "paired.csv").to_vec()).unwrap();
        assert_eq!(
            csv.lines().collect::<Vec<_>>(),
            [
                "method,baseline,n,mean_diff,se,ci_low,ci_high,excludes_zero",
                "rrs-5,one-split,3,0.25,0.125,0.5,1,true",
                "rrs-5,cv-5,3,0.125,0.125,-0.5,0.75,false",
                "rrs-5,bca,3,0,,,,",
                "rrs-2,one-split,3,-0.5,0.125,-1,-0.25,true",
            ]
        );
    }

    #[test]
    fn the_caption_counts_the_comparisons_and_names_the_exclusions() {
        let s = section(&four()).unwrap().unwrap();
        let c = &s.caption;
        assert!(c.contains("over 3 replicates"), "{c}");
        assert!(
            c.contains("4 comparisons: at 95% each, about 0.20 of them"),
            "{c}"
        );
        assert!(
            c.contains(
                "Excluding 0 (2 of 4): <code>rrs-5 - one-split</code>, \
                 <code>rrs-2 - one-split</code>."
            ),
            "{c}"
        );
        assert!(c.contains("Without an interval"), "{c}");
        assert!(c.contains("<code>rrs-5 - bca</code>"), "{c}");
        let table = s.table.as_deref().unwrap();
        assert!(
            table.contains("<td>[0.500, 1.000]</td><td>yes</td>"),
            "{table}"
        );
    }

    #[test]
    fn none_excluding_zero_says_none() {
        let s = section(&tables(vec![row("rrs-5", "cv-5", 0.1, Some((-0.2, 0.4)))]))
            .unwrap()
            .unwrap();
        assert!(s.caption.contains("1 comparison: "), "{}", s.caption);
        assert!(s.caption.contains("about 0.05 of them"), "{}", s.caption);
        assert!(
            s.caption.contains("Excluding 0 (0 of 1): none."),
            "{}",
            s.caption
        );
        assert!(!s.caption.contains("Without an interval"), "{}", s.caption);
    }

    #[test]
    fn the_same_rows_give_the_same_bytes() {
        let a = section(&four()).unwrap().unwrap();
        let b = section(&four()).unwrap().unwrap();
        assert_eq!(a.files, b.files);
    }

    #[test]
    fn no_rows_no_figure() {
        assert!(section(&tables(Vec::new())).unwrap().is_none());
    }

    #[test]
    fn groups_are_separated_by_an_empty_row() {
        let t = four();
        let rows = grouped(&t.paired);
        let gaps: Vec<bool> = slots(&rows).iter().map(Option::is_none).collect();
        assert_eq!(gaps, [false, false, false, true, false]);
    }
}
