//! Drawing with plotters: the embedded font, one drawing function rendered to both PNG and
//! SVG, and the shared colours and text sizes.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::Error;

/// DejaVu Sans, embedded so figures render the same on a machine without fonts.
/// Its license is `assets/DejaVuSans-LICENSE.txt`.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The family every text of a figure uses; in SVG files it is the `font-family`.
pub(crate) const FAMILY: &str = "sans-serif";

/// Registers the embedded font with plotters' `ab_glyph` backend, once per process.
fn font() -> Result<(), Error> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok()
            && plotters::style::register_font(FAMILY, FontStyle::Bold, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Draw {
            figure: "font".to_string(),
            message: "the embedded DejaVu Sans does not parse".to_string(),
        })
    }
}

/// Text sizes in pixels.
pub(crate) const TITLE: u32 = 26;
pub(crate) const LABEL: u32 = 18;
pub(crate) const TICK: u32 = 15;

/// A text style of the embedded font.
pub(crate) fn text(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

/// Colours for series: Tableau 10, readable on white and told apart in print.
pub(crate) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of series `i`.
pub(crate) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A figure: its size and a drawing function generic over the backend, so the PNG and the
/// SVG are drawn by the same code.
pub(crate) trait Chart {
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws onto `root`, which is already filled white.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// `stem.png` and `stem.svg` of a chart.
pub(crate) fn render(chart: &impl Chart, stem: &str) -> Result<Vec<(String, Vec<u8>)>, Error> {
    font()?;
    let fail = |message: String| Error::Draw {
        figure: stem.to_string(),
        message,
    };
    let (w, h) = chart.size();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        chart.draw(&root).map_err(|e| fail(e.to_string()))?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    let mut rgb = vec![0u8; (w as usize) * (h as usize) * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        chart.draw(&root).map_err(|e| fail(e.to_string()))?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // A rerun redraws every figure, and deflate at the default level (6) was most of
        // the report's time. On the paper grid's five figures level 1 writes 0.52 MB in
        // 0.08 s against 0.31 MB in 0.15 s; png's `Fast` (fdeflate) as fast, but 1.16 MB.
        enc.set_deflate_compression(png::DeflateCompression::Level(1));
        let mut writer = enc.write_header().map_err(|e| fail(e.to_string()))?;
        writer
            .write_image_data(&rgb)
            .map_err(|e| fail(e.to_string()))?;
        writer.finish().map_err(|e| fail(e.to_string()))?;
    }
    Ok(vec![
        (format!("{stem}.png"), png_bytes),
        (format!("{stem}.svg"), svg.into_bytes()),
    ])
}

/// A range around `lo..hi` with 5% room on each side (and some room when they are equal).
pub(crate) fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let pad = if hi > lo {
        (hi - lo) * 0.05
    } else {
        lo.abs().max(1.0) * 0.1
    };
    (lo - pad)..(hi + pad)
}

/// The smallest and largest of some numbers.
pub(crate) fn extent(xs: impl IntoIterator<Item = f64>) -> (f64, f64) {
    xs.into_iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        })
}

/// The label of category `i` at a tick `x` of a categorical axis drawn on `-0.5..n - 0.5`:
/// the name at whole positions, nothing between them.
pub(crate) fn category(names: &[String], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
        names[i as usize].clone()
    } else {
        String::new()
    }
}

/// What a legend entry shows before its text.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Mark {
    /// A solid line.
    Line(RGBColor),
    /// A dashed line.
    Dashed(RGBColor),
    /// A filled dot.
    Dot(RGBColor),
    /// A hollow dot.
    Ring(RGBColor),
    /// A filled square.
    Patch(RGBColor),
}

/// Height of a legend strip holding `items` in rows across `width` pixels.
fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[(Mark, String)],
    width: u32,
) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut x = 20;
    for (i, (_, label)) in items.iter().enumerate() {
        let w = area
            .estimate_text_size(label, &text(TICK))
            .map(|(w, _)| w)
            .unwrap_or(8 * label.len() as u32)
            + 60;
        if x + w > width && !rows.last().is_some_and(Vec::is_empty) {
            rows.push(Vec::new());
            x = 20;
        }
        if let Some(r) = rows.last_mut() {
            r.push(i);
        }
        x += w;
    }
    rows
}

/// Splits a strip off the bottom of `root` and draws the legend there, entries left to
/// right; returns the area above it for the chart.
pub(crate) fn with_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    items: &[(Mark, String)],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    if items.is_empty() {
        return Ok(root.clone());
    }
    let (w, h) = root.dim_in_pixel();
    let rows = legend_rows(root, items, w);
    let strip = 12 + 28 * rows.len() as u32;
    let (main, bottom) = root.split_vertically(h.saturating_sub(strip));
    for (r, row) in rows.iter().enumerate() {
        let y = 14 + 28 * r as i32;
        let mut x = 80;
        for &i in row {
            let (mark, label) = &items[i];
            match *mark {
                Mark::Line(c) => {
                    bottom.draw(&PathElement::new([(x, y), (x + 30, y)], c.stroke_width(3)))?
                }
                Mark::Dashed(c) => {
                    bottom.draw(&PathElement::new([(x, y), (x + 12, y)], c.stroke_width(3)))?;
                    bottom.draw(&PathElement::new(
                        [(x + 18, y), (x + 30, y)],
                        c.stroke_width(3),
                    ))?
                }
                Mark::Dot(c) => bottom.draw(&Circle::new((x + 15, y), 6, c.filled()))?,
                Mark::Ring(c) => bottom.draw(&Circle::new((x + 15, y), 6, c.stroke_width(2)))?,
                Mark::Patch(c) => bottom.draw(&Rectangle::new(
                    [(x + 5, y - 8), (x + 25, y + 8)],
                    c.mix(0.6).filled(),
                ))?,
            }
            bottom.draw(&Text::new(
                label.clone(),
                (x + 38, y - (TICK as i32) / 2),
                text(TICK),
            ))?;
            let tw = bottom
                .estimate_text_size(label, &text(TICK))
                .map(|(w, _)| w)
                .unwrap_or(8 * label.len() as u32);
            x += tw as i32 + 60;
        }
    }
    Ok(main)
}

/// Tick labels for an axis over `range`: as many decimals as the tick step needs, never
/// `-0`.
pub(crate) fn ticks(range: &std::ops::Range<f64>) -> impl Fn(&f64) -> String + use<> {
    let step = (range.end - range.start).abs() / 10.0;
    let d = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        1
    };
    move |v: &f64| {
        let s = format!("{v:.d$}");
        if s.trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            s.trim_start_matches('-').to_string()
        } else {
            s
        }
    }
}

/// The label at a tick `x` of an axis of `n` ranked items drawn on `-0.5..n - 0.5`: the
/// 1-based rank at whole positions, about twenty of them at most.
pub(crate) fn rank(n: usize, x: f64) -> String {
    let step = n.div_ceil(20).max(1);
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < n && (i as usize).is_multiple_of(step) {
        format!("{}", i as usize + 1)
    } else {
        String::new()
    }
}
