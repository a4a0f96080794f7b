//! Figures as PNG and SVG (plotters), 1200 × 700 pixels.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::anyhow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use super::output::{partial_path, write_atomic};

/// Size of every figure, pixels.
pub const SIZE: (u32, u32) = (1200, 700);

/// One line of a figure.
pub struct Series<'a> {
    /// Legend text.
    pub label: &'a str,
    /// Line colour.
    pub color: RGBColor,
    /// (x, y) points, x increasing.
    pub points: &'a [(f64, f64)],
}

/// A line figure.
pub struct LineFigure<'a> {
    /// Title.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// The lines.
    pub series: Vec<Series<'a>>,
    /// The x window shown.
    pub x_range: (f64, f64),
}

/// Registers the embedded font for the bitmap backends' text (once).
pub fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The PNG backend draws text with ab_glyph from this embedded font.
        if register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).is_err() {
            eprintln!("flexcrank: warning: embedded font rejected; figures will lack text");
        }
    });
}

/// Keeps, per horizontal pixel bucket, the first, smallest and largest
/// point, so a line of 10⁵ points draws as its true envelope in ~3·buckets.
pub fn envelope(points: &[(f64, f64)], x: (f64, f64), buckets: usize) -> Vec<(f64, f64)> {
    let inside: Vec<&(f64, f64)> = points.iter().filter(|p| p.0 >= x.0 && p.0 <= x.1).collect();
    if inside.len() <= 3 * buckets {
        return inside.into_iter().copied().collect();
    }
    let width = (x.1 - x.0) / buckets as f64;
    let mut out = Vec::with_capacity(3 * buckets);
    let mut i = 0;
    while i < inside.len() {
        let b = ((inside[i].0 - x.0) / width) as usize;
        let mut j = i;
        let (mut lo, mut hi) = (inside[i], inside[i]);
        while j < inside.len() && (((inside[j].0 - x.0) / width) as usize) == b {
            if inside[j].1 < lo.1 {
                lo = inside[j];
            }
            if inside[j].1 > hi.1 {
                hi = inside[j];
            }
            j += 1;
        }
        let mut pts = [*inside[i], *lo, *hi];
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        out.extend(pts);
        i = j;
    }
    out
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &LineFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let lines: Vec<Vec<(f64, f64)>> = fig
        .series
        .iter()
        .map(|s| envelope(s.points, fig.x_range, SIZE.0 as usize))
        .collect();
    let (mut y0, mut y1) = lines
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    if !(y0.is_finite() && y1.is_finite()) || y1 - y0 <= 0.0 {
        (y0, y1) = (y0.min(0.0) - 1.0, y1.max(0.0) + 1.0);
    }
    let pad = 0.05 * (y1 - y0);
    let mut chart = ChartBuilder::on(root)
        .caption(fig.title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(fig.x_range.0..fig.x_range.1, (y0 - pad)..(y1 + pad))?;
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()?;
    for (s, pts) in fig.series.iter().zip(lines) {
        let color = s.color;
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(s.label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()
}

/// A histogram figure.
pub struct HistFigure<'a> {
    /// Title.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// The values.
    pub values: &'a [f64],
    /// Number of bins.
    pub bins: usize,
}

fn draw_hist<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &HistFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let lo = fig.values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fig.values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let width = (hi - lo) / fig.bins as f64;
    let mut counts = vec![0u32; fig.bins];
    for v in fig.values {
        let b = (((v - lo) / width) as usize).min(fig.bins - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(fig.title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(lo..hi, 0u32..(top + top / 10 + 1))?;
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc("samples")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()?;
    for style in [BLUE.mix(0.6).filled(), WHITE.stroke_width(2)] {
        chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x0 = lo + width * i as f64;
            Rectangle::new([(x0, 0), (x0 + width, c)], style)
        }))?;
    }
    root.present()
}

/// A stability map: the largest Floquet multiplier over crank speed (one
/// slider mass: a line, the unstable speeds shaded) or over crank speed
/// and slider mass (cells, the unstable ones red); NaN marks a speed
/// beyond the model (grey).
pub struct StabilityFigure<'a> {
    /// Title.
    pub title: &'a str,
    /// Crank speeds, rad/s, increasing.
    pub speeds: &'a [f64],
    /// Slider masses, kg, increasing.
    pub masses: &'a [f64],
    /// The largest |μ|, one row per mass, one value per speed.
    pub values: &'a [Vec<f64>],
}

/// The half-way points around each of `xs` (the cells a grid point owns).
fn cell_edges(xs: &[f64]) -> Vec<(f64, f64)> {
    let half = |i: usize, j: usize| 0.5 * (xs[i] + xs[j]);
    let pad = if xs.len() > 1 {
        0.5 * (xs[1] - xs[0])
    } else {
        0.5 * xs[0].abs().max(1.0)
    };
    (0..xs.len())
        .map(|i| {
            let lo = if i == 0 { xs[0] - pad } else { half(i - 1, i) };
            let hi = if i + 1 == xs.len() {
                xs[i]
                    + if xs.len() > 1 {
                        0.5 * (xs[i] - xs[i - 1])
                    } else {
                        pad
                    }
            } else {
                half(i, i + 1)
            };
            (lo, hi)
        })
        .collect()
}

fn draw_stability<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &StabilityFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let xe = cell_edges(fig.speeds);
    let (x0, x1) = (xe[0].0, xe[xe.len() - 1].1);
    let unstable = |v: f64| v > 1.0 + 1e-6;
    if fig.masses.len() == 1 {
        let row = &fig.values[0];
        let finite = row.iter().copied().filter(|v| v.is_finite());
        let lo = finite.clone().fold(f64::INFINITY, f64::min).min(1.0);
        let hi = finite.fold(f64::NEG_INFINITY, f64::max).max(1.0);
        let pad = 0.05 * (hi - lo).max(1e-9);
        let (y0, y1) = (lo - pad, hi + pad);
        let mut chart = ChartBuilder::on(root)
            .caption(fig.title, ("sans-serif", 24))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(100)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("crank speed, rad/s")
            .y_desc("largest |μ|")
            .label_style(("sans-serif", 18))
            .axis_desc_style(("sans-serif", 20))
            .draw()?;
        chart.draw_series(
            row.iter()
                .zip(&xe)
                .filter(|(v, _)| unstable(**v))
                .map(|(_, &(a, b))| Rectangle::new([(a, y0), (b, y1)], RED.mix(0.25).filled())),
        )?;
        chart.draw_series(LineSeries::new(
            [(x0, 1.0), (x1, 1.0)],
            BLACK.mix(0.6).stroke_width(1),
        ))?;
        // Speeds beyond the model (NaN) in grey, the line broken there.
        chart.draw_series(
            row.iter()
                .zip(&xe)
                .filter(|(v, _)| v.is_nan())
                .map(|(_, &(a, b))| Rectangle::new([(a, y0), (b, y1)], BLACK.mix(0.15).filled())),
        )?;
        let mut run = Vec::new();
        for (&x, &v) in fig.speeds.iter().zip(row) {
            if v.is_finite() {
                run.push((x, v));
            } else if !run.is_empty() {
                chart.draw_series(LineSeries::new(
                    std::mem::take(&mut run),
                    BLUE.stroke_width(2),
                ))?;
            }
        }
        chart.draw_series(LineSeries::new(run, BLUE.stroke_width(2)))?;
        return root.present();
    }
    let ye = cell_edges(fig.masses);
    let (y0, y1) = (ye[0].0, ye[ye.len() - 1].1);
    let mut chart = ChartBuilder::on(root)
        .caption(fig.title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("crank speed, rad/s")
        .y_desc("slider mass, kg")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()?;
    // Stable cells in blues by how fast their vibrations decay (|μ| from
    // the grid's smallest to 1), unstable ones red.
    let low = fig
        .values
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min)
        .min(1.0 - 1e-9);
    for (row, &(ya, yb)) in fig.values.iter().zip(&ye) {
        chart.draw_series(row.iter().zip(&xe).map(|(&v, &(xa, xb))| {
            let color = if v.is_nan() {
                BLACK.mix(0.15)
            } else if unstable(v) {
                RED.mix(0.85)
            } else {
                let f = ((v - low) / (1.0 - low)).clamp(0.0, 1.0);
                let c = (255.0 * (1.0 - 0.7 * f)) as u8;
                RGBColor(c, c, 255).mix(1.0)
            };
            Rectangle::new([(xa, ya), (xb, yb)], color.filled())
        }))?;
    }
    root.present()
}

/// A heat map over two swept keys: one cell per grid point, coloured by
/// its value (viridis, the grid's least to its largest), the value written
/// in the cell, a colour bar beside.
pub struct HeatFigure<'a> {
    /// Title.
    pub title: &'a str,
    /// x-axis label, with its unit.
    pub x_label: &'a str,
    /// y-axis label, with its unit.
    pub y_label: &'a str,
    /// What the colour shows, with its unit.
    pub value_label: &'a str,
    /// The x key's values, increasing.
    pub xs: &'a [f64],
    /// The y key's values, increasing.
    pub ys: &'a [f64],
    /// One row per y, one value per x; NaN: no value (grey).
    pub values: &'a [Vec<f64>],
}

fn draw_heat<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &HeatFigure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    use plotters::style::colors::colormaps::ViridisRGB;
    root.fill(&WHITE)?;
    let (main, bar) = root.split_horizontally(SIZE.0 - 170);
    let finite = || {
        fig.values
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
    };
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let color = |v: f64| {
        if v.is_finite() {
            ViridisRGB::get_color_normalized(v, lo, hi)
        } else {
            RGBColor(200, 200, 200)
        }
    };
    let (xe, ye) = (cell_edges(fig.xs), cell_edges(fig.ys));
    let mut chart = ChartBuilder::on(&main)
        .caption(fig.title, ("sans-serif", 24))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(xe[0].0..xe[xe.len() - 1].1, ye[0].0..ye[ye.len() - 1].1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()?;
    for (row, &(ya, yb)) in fig.values.iter().zip(&ye) {
        chart.draw_series(
            row.iter()
                .zip(&xe)
                .map(|(&v, &(xa, xb))| Rectangle::new([(xa, ya), (xb, yb)], color(v).filled())),
        )?;
    }
    // The values in the cells, when there is room for them.
    if fig.xs.len() <= 12 && fig.ys.len() <= 16 {
        for (row, &y) in fig.values.iter().zip(fig.ys) {
            for (&v, &x) in row.iter().zip(fig.xs) {
                let f = if v.is_finite() {
                    (v - lo) / (hi - lo)
                } else {
                    1.0
                };
                let ink = if f > 0.6 { BLACK } else { WHITE };
                chart.draw_series(std::iter::once(Text::new(
                    format!("{v:.4}"),
                    (x, y),
                    ("sans-serif", 15).into_font().color(&ink).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        ),
                    ),
                )))?;
            }
        }
    }
    // The colour bar.
    let steps = 64;
    let mut scale = ChartBuilder::on(&bar)
        .margin_top(60)
        .margin_bottom(75)
        .margin_right(10)
        .y_label_area_size(90)
        .caption(fig.value_label, ("sans-serif", 16))
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    scale
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style(("sans-serif", 15))
        .draw()?;
    scale.draw_series((0..steps).map(|i| {
        let (a, b) = (
            lo + (hi - lo) * i as f64 / steps as f64,
            lo + (hi - lo) * (i + 1) as f64 / steps as f64,
        );
        Rectangle::new([(0.0, a), (1.0, b)], color(0.5 * (a + b)).filled())
    }))?;
    root.present()
}

/// What a figure draws.
pub enum Figure<'a> {
    /// Lines.
    Lines(LineFigure<'a>),
    /// A histogram.
    Hist(HistFigure<'a>),
    /// A stability map.
    Stability(StabilityFigure<'a>),
    /// A heat map.
    Heat(HeatFigure<'a>),
}

/// Writes `<stem>.png` and `<stem>.svg`; returns their paths.
pub fn save(stem: &Path, fig: &Figure) -> anyhow::Result<Vec<PathBuf>> {
    fonts();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    // PNG: the encoder picks the format from the extension, so the
    // temporary file ends in .png too.
    let tmp = partial_path(&png).with_extension("partial.png");
    {
        let root = BitMapBackend::new(&tmp, SIZE).into_drawing_area();
        match fig {
            Figure::Lines(f) => draw_lines(&root, f),
            Figure::Hist(f) => draw_hist(&root, f),
            Figure::Stability(f) => draw_stability(&root, f),
            Figure::Heat(f) => draw_heat(&root, f),
        }
        .map_err(|e| anyhow!("cannot draw {}: {e}", png.display()))?;
    }
    std::fs::rename(&tmp, &png)
        .map_err(|e| anyhow!("cannot rename {} to {}: {e}", tmp.display(), png.display()))?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
        match fig {
            Figure::Lines(f) => draw_lines(&root, f),
            Figure::Hist(f) => draw_hist(&root, f),
            Figure::Stability(f) => draw_stability(&root, f),
            Figure::Heat(f) => draw_heat(&root, f),
        }
        .map_err(|e| anyhow!("cannot draw {}: {e}", svg.display()))?;
    }
    write_atomic(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}
