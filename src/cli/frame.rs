//! One frame of `flexcrank animate`: the mechanism drawn to scale in the
//! base frame, above a time strip of the rod's midspan deflection.
//!
//! **The mechanism panel** maps the base frame (x right, y up, m) to
//! pixels (x right, y down) with one scale k for both axes, so that
//! lengths and angles are drawn true:
//!
//! ```text
//! px = cx + k (x − xc),   py = cy − k (y − yc),   k = min(w / Δx, h / Δy)
//! ```
//!
//! (w × h: the panel's drawing region, centre (cx, cy); Δx × Δy, centre
//! (xc, yc): a box around the crank's circle, the slider's whole stroke
//! and every frame's deformed links, so the picture holds still while
//! the mechanism moves). The links are the [`Deformed`] strips of
//! [`flexcrank::scene`], their elastic part magnified by the scale the
//! frame states, drawn as bands of the tubes' outer diameters, each
//! segment coloured by its |bending strain| through [`colour`] on one
//! full scale for the whole film (the largest of any frame, stated in the
//! legend). The slider is a square of its edge on two rails at y = e;
//! the joints are circles: O white on its ground, the crank pin A in
//! [`PIN`] red, B white. The slider is filled with [`SLIDER`] orange.
//! These two colours appear nowhere else, so a test can find them.
//! Strain colours come in [`LEVELS`] steps, so that a frame's colours fit
//! the GIF's 256 ([`palette`]).
//!
//! **The time strip** shows mid_defl (µm) over the film's whole time
//! window, pale ahead of the current time and dark behind it, with a
//! cursor at the frame's time. It is drawn from a [`Trace`]: per pixel
//! column, the smallest and largest value of every solver step there, so
//! the 238 Hz vibration draws as its true envelope.
//!
//! **One file** for one picture: the panel's mapping, the bands of the
//! links, the joints, the labels and the strip share the frame's layout and
//! fonts; the GIF around it is `animate`, its colours `palette`.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use flexcrank::model::NodeInfo;
use flexcrank::scene::{colour, Deformed, Geometry, Joints, Planar};
use flexcrank::State;

use super::palette::Palette;

/// Fill of the slider (no other element uses it).
pub const SLIDER: RGBColor = RGBColor(235, 140, 35);
/// Fill of the crank pin A (no other element uses it).
pub const PIN: RGBColor = RGBColor(205, 35, 35);
/// Outlines, text, the cursor.
const INK: RGBColor = RGBColor(20, 20, 20);
/// Rails and the ground.
const RAIL: RGBColor = RGBColor(150, 150, 150);
/// The strip's grid.
const GRID: RGBColor = RGBColor(225, 225, 225);
/// The trace behind the cursor: Figure 3's blue.
const TRACE: RGBColor = RGBColor(31, 90, 180);
/// The trace ahead of the cursor.
const TRACE_AHEAD: RGBColor = RGBColor(185, 205, 235);
/// Points drawn per beam element: the cubic is smooth at this many.
const PER_ELEMENT: usize = 16;
/// Steps of the strain colour map (and of its bar).
pub const LEVELS: usize = 64;

/// The strain colour of `t` in [0, 1], in one of [`LEVELS`] steps.
fn strain_colour(t: f64) -> RGBColor {
    let step = (t.clamp(0.0, 1.0) * (LEVELS - 1) as f64).round();
    let [r, g, b] = colour(step / (LEVELS - 1) as f64);
    let byte = |v: f32| (v * 255.0).round() as u8;
    RGBColor(byte(r), byte(g), byte(b))
}

/// `a` mixed with `b`: a share `f` of `b`.
fn blend(a: RGBColor, b: RGBColor, f: f64) -> [u8; 3] {
    let m = |x: u8, y: u8| (f64::from(x) * (1.0 - f) + f64::from(y) * f).round() as u8;
    [m(a.0, b.0), m(a.1, b.1), m(a.2, b.2)]
}

/// The frames' palette (at most 256 colours): every colour drawn on
/// purpose, the strain levels, a ramp of 64 greys for the text, and
/// blends of the colours that are drawn antialiased over white or ink.
pub fn palette() -> Palette {
    let fixed = [WHITE, INK, RAIL, GRID, SLIDER, PIN, TRACE, TRACE_AHEAD].map(|c| [c.0, c.1, c.2]);
    let greys = (0..64u8).map(|i| [i * 4; 3]);
    let levels = (0..LEVELS).map(|i| {
        let c = strain_colour(i as f64 / (LEVELS - 1) as f64);
        [c.0, c.1, c.2]
    });
    let mut blends = Vec::new();
    for (c, n) in [
        (TRACE, 16),
        (TRACE_AHEAD, 6),
        (SLIDER, 6),
        (PIN, 6),
        (RAIL, 4),
    ] {
        for i in 1..n {
            let f = i as f64 / n as f64;
            blends.push(blend(c, WHITE, f));
            if c == SLIDER || c == PIN {
                blends.push(blend(c, INK, f));
            }
        }
    }
    Palette::new(fixed.into_iter().chain(levels).chain(greys).chain(blends))
}

/// The mechanism panel's map from the base frame to pixels (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Pixels per metre, both axes.
    pub k: f64,
    /// Pixel centre of the drawing region.
    pub centre_px: (f64, f64),
    /// Base-frame point drawn at the centre, m.
    pub centre: [f64; 2],
}

impl View {
    /// Fits the box `[x0, x1] × [y0, y1]` (m) into the pixel region
    /// `(left, top)`–`(right, bottom)`, centred, one scale for both axes.
    pub fn fit(bounds: [f64; 4], region: [f64; 4]) -> Self {
        let [x0, x1, y0, y1] = bounds;
        let [left, top, right, bottom] = region;
        let k = ((right - left) / (x1 - x0).max(1e-9)).min((bottom - top) / (y1 - y0).max(1e-9));
        View {
            k,
            centre_px: (0.5 * (left + right), 0.5 * (top + bottom)),
            centre: [0.5 * (x0 + x1), 0.5 * (y0 + y1)],
        }
    }

    /// A base-frame point in pixels, unrounded.
    pub fn at(&self, p: [f64; 2]) -> (f64, f64) {
        (
            self.centre_px.0 + self.k * (p[0] - self.centre[0]),
            self.centre_px.1 - self.k * (p[1] - self.centre[1]),
        )
    }

    /// A base-frame point, the nearest pixel.
    pub fn pixel(&self, p: [f64; 2]) -> (i32, i32) {
        let (x, y) = self.at(p);
        (x.round() as i32, y.round() as i32)
    }
}

/// mid_defl over the film's time window, kept per pixel column as the
/// first, smallest and largest value there (what a line of every step
/// would show at that width).
#[derive(Debug, Clone)]
pub struct Trace {
    t0: f64,
    t1: f64,
    /// Per column: (t, v) of the first, smallest and largest sample.
    columns: Vec<Option<[(f64, f64); 3]>>,
}

impl Trace {
    /// An empty trace of `[t0, t1]` in `columns` columns (at least 1).
    pub fn new(t0: f64, t1: f64, columns: usize) -> Self {
        Trace {
            t0,
            t1,
            columns: vec![None; columns.max(1)],
        }
    }

    /// Adds a sample (value in the unit drawn); outside the window it is
    /// ignored.
    pub fn push(&mut self, t: f64, v: f64) {
        if !(t >= self.t0 && t <= self.t1 && v.is_finite()) {
            return;
        }
        let n = self.columns.len();
        let i = (((t - self.t0) / (self.t1 - self.t0).max(f64::MIN_POSITIVE)) * n as f64) as usize;
        let c = &mut self.columns[i.min(n - 1)];
        match c {
            None => *c = Some([(t, v); 3]),
            Some([_, lo, hi]) => {
                if v < lo.1 {
                    *lo = (t, v);
                }
                if v > hi.1 {
                    *hi = (t, v);
                }
            }
        }
    }

    /// The time window, s.
    pub fn window(&self) -> (f64, f64) {
        (self.t0, self.t1)
    }

    /// The points to draw, in time order.
    pub fn points(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::with_capacity(3 * self.columns.len());
        for c in self.columns.iter().flatten() {
            let mut p = *c;
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            out.extend(p);
        }
        out
    }

    /// The smallest and largest value, or (−1, 1) for an empty or flat trace.
    pub fn range(&self) -> (f64, f64) {
        let (lo, hi) = self
            .columns
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                (a.min(c[1].1), b.max(c[2].1))
            });
        if lo.is_finite() && hi > lo {
            (lo, hi)
        } else if lo.is_finite() {
            (lo - 1.0, hi + 1.0)
        } else {
            (-1.0, 1.0)
        }
    }
}

/// What every frame of a film shares.
pub struct FilmSpec {
    /// Picture size, pixels.
    pub size: (u32, u32),
    /// The magnification of the elastic displacements.
    pub scale: f64,
    /// Simulated seconds per second of film is 1 / this.
    pub slow_motion: f64,
}

/// The frames' common layout and scales, and the scratch to draw one.
pub struct Film {
    spec: FilmSpec,
    geometry: Geometry,
    /// The mechanism panel's map.
    pub view: View,
    /// Height of the mechanism panel, pixels (the strip is below).
    panel_height: u32,
    /// Font size, pixels.
    font: f64,
    /// Rails' x range, m.
    rails: (f64, f64),
    /// The colour map's full scale: the largest |bending strain| of any frame.
    pub strain_full_scale: f64,
    trace: Trace,
    deformed: Deformed,
}

/// Bounds of points: [x0, x1, y0, y1].
fn grow(b: &mut [f64; 4], p: [f64; 2], pad: f64) {
    b[0] = b[0].min(p[0] - pad);
    b[1] = b[1].max(p[0] + pad);
    b[2] = b[2].min(p[1] - pad);
    b[3] = b[3].max(p[1] + pad);
}

/// The layout of a picture of `size`: font size, the mechanism panel's
/// height and its drawing region `[left, top, right, bottom]`, pixels.
fn layout(size: (u32, u32)) -> (f64, u32, [f64; 4]) {
    let (w, h) = (f64::from(size.0), f64::from(size.1));
    let font = (h / 32.0).min(w / 42.0).clamp(10.0, 40.0).round();
    let panel = (0.68 * h).round();
    let pad = font;
    let region = [pad, 2.2 * font, w - pad, panel - 2.4 * font];
    (font, panel as u32, region)
}

impl Film {
    /// The film of the states `frames` (non-empty, in time order) of a
    /// mechanism with nodes `nodes`; `trace` is mid_defl in µm over the
    /// film's time window.
    pub fn new(
        spec: FilmSpec,
        g: Geometry,
        nodes: &[NodeInfo],
        frames: &[State],
        trace: Trace,
    ) -> Self {
        let mut deformed = Deformed::new(nodes, PER_ELEMENT);
        let (r, l, e) = (g.crank_length, g.rod_length, g.offset);
        let half = 0.5 * g.crank_diameter.max(g.rod_diameter);
        let edge = g.slider_edge;
        // The rails span the slider's rigid stroke, B at the dead centres.
        let rails = (
            ((l - r).powi(2) - e * e).max(0.0).sqrt() - edge,
            ((l + r).powi(2) - e * e).max(0.0).sqrt() + edge,
        );
        let mut b = [0.0, 0.0, 0.0, 0.0];
        // The crank's circle, the ground under O, the rails.
        grow(&mut b, [-r, -r], half);
        grow(&mut b, [r, r], half);
        grow(&mut b, [0.0, -1.5 * g.crank_diameter], 0.0);
        grow(&mut b, [rails.0, e - 0.5 * edge], 0.0);
        grow(&mut b, [rails.1, e + 0.5 * edge], 0.0);
        let mut full = 0.0_f64;
        for st in frames {
            deformed.update(st, &g, spec.scale);
            let j = Joints::at(st, &g);
            let rod = j.rod_in_base();
            for p in &deformed.crank.points {
                grow(&mut b, j.crank.apply(*p), half);
            }
            for p in &deformed.rod.points {
                grow(&mut b, rod.apply(*p), half);
            }
            grow(&mut b, [j.slider.x, j.slider.y], 0.5 * edge);
            full = full
                .max(deformed.crank.max_strain())
                .max(deformed.rod.max_strain());
        }
        let (font, panel_height, region) = layout(spec.size);
        let view = View::fit(b, region);
        Film {
            spec,
            geometry: g,
            view,
            panel_height,
            font,
            rails,
            strain_full_scale: if full > 0.0 { full } else { 1e-6 },
            trace,
            deformed,
        }
    }

    /// Draws the frame of state `st` on `root` (the whole picture) and
    /// presents it.
    ///
    /// # Errors
    /// The backend's.
    pub fn draw<DB: DrawingBackend>(
        &mut self,
        root: &DrawingArea<DB, Shift>,
        st: &State,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(self.panel_height);
        self.mechanism(&top, st)?;
        self.legend(&top, st)?;
        self.strip(&bottom, st)?;
        root.present()
    }

    fn text(&self, size: f64) -> TextStyle<'static> {
        ("sans-serif", size).into_font().color(&INK)
    }

    /// A link's strip as a band of pixel width `width`: one quadrilateral
    /// per segment between offsets along the vertices' mean normals (so
    /// neighbours share edges), each in the colour of its mean |strain|,
    /// with round ends.
    fn band<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        frame: &Planar,
        points: &[[f64; 2]],
        strain: &[f64],
        width: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let px: Vec<(f64, f64)> = points
            .iter()
            .map(|p| self.view.at(frame.apply(*p)))
            .collect();
        let n = px.len();
        if n < 2 {
            return Ok(());
        }
        let hw = 0.5 * width.max(2.0);
        let round = |p: (f64, f64)| (p.0.round() as i32, p.1.round() as i32);
        let unit = |a: (f64, f64), b: (f64, f64)| {
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len = dx.hypot(dy).max(1e-12);
            (dx / len, dy / len)
        };
        // The offsets at each vertex, along the normal of the mean direction.
        let sides: Vec<((f64, f64), (f64, f64))> = (0..n)
            .map(|i| {
                let d0 = unit(px[i.saturating_sub(1)], px[i]);
                let d1 = unit(px[i], px[(i + 1).min(n - 1)]);
                let d = match i {
                    0 => d1,
                    _ if i == n - 1 => d0,
                    _ => unit((0.0, 0.0), (d0.0 + d1.0, d0.1 + d1.1)),
                };
                let (nx, ny) = (-d.1 * hw, d.0 * hw);
                ((px[i].0 + nx, px[i].1 + ny), (px[i].0 - nx, px[i].1 - ny))
            })
            .collect();
        let paint = |i: usize| {
            strain_colour(0.5 * (strain[i].abs() + strain[i + 1].abs()) / self.strain_full_scale)
        };
        for (p, c) in [(px[0], paint(0)), (px[n - 1], paint(n - 2))] {
            area.draw(&Circle::new(round(p), hw.round() as i32, c.filled()))?;
        }
        for i in 0..n - 1 {
            let (l0, r0) = sides[i];
            let (l1, r1) = sides[i + 1];
            // One pixel into the next segment, which is drawn over it:
            // the rasteriser leaves no seam between them.
            let d = unit(px[i], px[i + 1]);
            let on = |p: (f64, f64)| round((p.0 + d.0, p.1 + d.1));
            area.draw(&Polygon::new(
                vec![round(l0), on(l1), on(r1), round(r0)],
                paint(i).filled(),
            ))?;
        }
        Ok(())
    }

    fn mechanism<DB: DrawingBackend>(
        &mut self,
        area: &DrawingArea<DB, Shift>,
        st: &State,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let g = self.geometry;
        let v = self.view;
        self.deformed.update(st, &g, self.spec.scale);
        let j = Joints::at(st, &g);
        let rod = j.rod_in_base();
        let edge = g.slider_edge;
        // Rails: the slider runs between them.
        for y in [g.offset - 0.5 * edge, g.offset + 0.5 * edge] {
            area.draw(&PathElement::new(
                vec![v.pixel([self.rails.0, y]), v.pixel([self.rails.1, y])],
                RAIL.stroke_width(2),
            ))?;
        }
        // The ground under O.
        let d = v.k * g.crank_diameter;
        let (ox, oy) = v.at([0.0, 0.0]);
        let tri = [
            (ox, oy),
            (ox - 0.7 * d, oy + 1.3 * d),
            (ox + 0.7 * d, oy + 1.3 * d),
        ];
        area.draw(&Polygon::new(
            tri.iter()
                .map(|p| (p.0.round() as i32, p.1.round() as i32))
                .collect::<Vec<_>>(),
            RAIL.filled(),
        ))?;
        // The slider.
        let s = j.slider;
        let (c0, c1) = (
            v.pixel([s.x - 0.5 * edge, s.y + 0.5 * edge]),
            v.pixel([s.x + 0.5 * edge, s.y - 0.5 * edge]),
        );
        area.draw(&Rectangle::new([c0, c1], SLIDER.filled()))?;
        area.draw(&Rectangle::new([c0, c1], INK.stroke_width(1)))?;
        // The links.
        let dc = &self.deformed.crank;
        self.band(
            area,
            &j.crank,
            &dc.points,
            &dc.strain,
            v.k * g.crank_diameter,
        )?;
        let dr = &self.deformed.rod;
        self.band(area, &rod, &dr.points, &dr.strain, v.k * g.rod_diameter)?;
        // The joints.
        let radius = (0.4 * v.k * g.rod_diameter).max(4.0).round() as i32;
        for (p, fill) in [
            ([0.0, 0.0], WHITE),
            ([rod.x, rod.y], PIN),
            (rod.apply([g.rod_length, 0.0]), WHITE),
        ] {
            area.draw(&Circle::new(v.pixel(p), radius, fill.filled()))?;
            area.draw(&Circle::new(v.pixel(p), radius, INK.stroke_width(1)))?;
        }
        Ok(())
    }

    /// Time, crank speed and the magnification above; the length scale
    /// and the colour bar below.
    fn legend<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        st: &State,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (w, _) = area.dim_in_pixel();
        let f = self.font;
        let pad = f.round() as i32;
        let style = self.text(f);
        let mut left = format!("t = {:.3} s    crank speed {:.1} rad/s", st.time, st.omega);
        if self.spec.slow_motion != 1.0 {
            left.push_str(&format!("    slow motion ×{}", self.spec.slow_motion));
        }
        area.draw(&Text::new(left, (pad, (0.5 * f) as i32), style.clone()))?;
        area.draw(&Text::new(
            format!("elastic deflection ×{}", self.spec.scale),
            (w as i32 - pad, (0.5 * f) as i32),
            style.pos(Pos::new(HPos::Right, VPos::Top)),
        ))?;
        // The length scale: a round length near a sixth of the width.
        let y = self.panel_height as i32 - (1.2 * f) as i32;
        let target = f64::from(w) / 6.0 / self.view.k;
        let decade = 10f64.powf(target.log10().floor());
        let len = [5.0, 2.0, 1.0]
            .into_iter()
            .map(|m| m * decade)
            .find(|&l| l <= target)
            .unwrap_or(decade);
        let bar = (len * self.view.k).round() as i32;
        let small = self.text(0.85 * f);
        let mid = small.pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&PathElement::new(
            vec![(pad, y), (pad + bar, y)],
            INK.stroke_width(3),
        ))?;
        for x in [pad, pad + bar] {
            area.draw(&PathElement::new(
                vec![(x, y - 4), (x, y + 4)],
                INK.stroke_width(2),
            ))?;
        }
        area.draw(&Text::new(
            format!("{} mm", len * 1e3),
            (pad + bar + pad / 2, y),
            mid.clone(),
        ))?;
        // The colour bar.
        let full = format!("{:.0} µε", self.strain_full_scale * 1e6);
        let (tw, _) = area.estimate_text_size(&full, &small)?;
        let bar_w = (0.22 * f64::from(w)) as i32;
        let x1 = w as i32 - pad - tw as i32 - pad / 2;
        let x0 = x1 - bar_w;
        let h = (0.35 * f) as i32;
        for i in 0..LEVELS {
            let c = strain_colour(i as f64 / (LEVELS - 1) as f64);
            let xa = x0 + (i as i32 * bar_w) / LEVELS as i32;
            let xb = x0 + ((i as i32 + 1) * bar_w) / LEVELS as i32;
            area.draw(&Rectangle::new([(xa, y - h), (xb, y + h)], c.filled()))?;
        }
        area.draw(&Text::new(full, (x1 + pad / 2, y), mid))?;
        area.draw(&Text::new(
            "|bending strain|  0",
            (x0 - pad / 2, y),
            small.pos(Pos::new(HPos::Right, VPos::Center)),
        ))?;
        Ok(())
    }

    fn strip<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        st: &State,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let f = self.font;
        let (t0, t1) = self.trace.window();
        let (lo, hi) = self.trace.range();
        let pad = 0.08 * (hi - lo);
        let mut chart = ChartBuilder::on(area)
            .margin_left(f as u32)
            .margin_right((1.5 * f) as u32)
            .margin_top((0.4 * f) as u32)
            .margin_bottom((0.4 * f) as u32)
            .x_label_area_size((2.2 * f) as u32)
            .y_label_area_size((3.8 * f) as u32)
            .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))?;
        // As many decimals as a tick step of a quarter of the span needs.
        let decimals = (1.0 - (0.25 * (hi - lo)).log10().floor()).clamp(0.0, 6.0) as usize;
        let y_label = |v: &f64| format!("{v:.decimals$}");
        chart
            .configure_mesh()
            .x_desc("t, s")
            .y_desc("mid_defl, µm")
            .x_labels(6)
            .y_labels(4)
            .y_label_formatter(&y_label)
            .label_style(self.text(0.8 * f))
            .axis_desc_style(self.text(0.85 * f))
            .bold_line_style(GRID)
            .light_line_style(WHITE)
            .draw()?;
        let points = self.trace.points();
        let now = st.time;
        let split = points.partition_point(|p| p.0 <= now);
        chart.draw_series(LineSeries::new(
            points[split.saturating_sub(1)..].iter().copied(),
            TRACE_AHEAD.stroke_width(1),
        ))?;
        chart.draw_series(LineSeries::new(
            points[..split].iter().copied(),
            TRACE.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(now, lo - pad), (now, hi + pad)],
            INK.stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(Circle::new(
            (now, st.mid_defl * 1e6),
            (0.25 * f).max(2.0) as i32,
            INK.filled(),
        )))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexcrank::{ModelConfig, Simulator};

    /// Draws frames of a run into memory and looks at the pixels where the
    /// view puts the slider's centre and the crank pin: their colours are
    /// there, so what is drawn is where the map says.
    #[test]
    fn slider_and_pin_are_drawn_where_the_view_puts_them() {
        super::super::plot::fonts();
        let cfg = ModelConfig::paper_max_stiffness();
        let mut sim = Simulator::new(&cfg).unwrap();
        let g = Geometry::new(&cfg);
        let mut frames = Vec::new();
        let mut trace = Trace::new(0.0, 0.3, 400);
        for n in 1..=30_000u64 {
            let st = sim.step(0.0).unwrap();
            trace.push(st.time, st.mid_defl * 1e6);
            if n % 7_500 == 0 {
                frames.push(st.clone());
            }
        }
        let size = (640, 480);
        let spec = FilmSpec {
            size,
            scale: 1000.0,
            slow_motion: 1.0,
        };
        let mut film = Film::new(spec, g, sim.node_info(), &frames, trace);
        let mut buf = vec![0u8; 3 * size.0 as usize * size.1 as usize];
        let at = |buf: &[u8], (x, y): (i32, i32)| {
            let i = 3 * (y as usize * size.0 as usize + x as usize);
            RGBColor(buf[i], buf[i + 1], buf[i + 2])
        };
        for st in &frames {
            {
                let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
                film.draw(&root, st).unwrap();
            }
            let j = Joints::at(st, &g);
            let rod = j.rod_in_base();
            // The slider's centre is under B's joint circle: look beside
            // it, half-way to the slider's lower edge.
            let below = film
                .view
                .pixel([st.slider_x, g.offset - 0.3 * g.slider_edge]);
            assert_eq!(at(&buf, below), SLIDER, "t = {}", st.time);
            assert_eq!(
                at(&buf, film.view.pixel([rod.x, rod.y])),
                PIN,
                "t = {}",
                st.time
            );
        }
    }

    /// The trace keeps each column's extremes, in time order.
    #[test]
    fn trace_keeps_the_envelope() {
        let mut tr = Trace::new(0.0, 1.0, 2);
        for (t, v) in [(0.1, 1.0), (0.2, -3.0), (0.3, 2.0), (0.7, 5.0), (1.5, 9.0)] {
            tr.push(t, v);
        }
        assert_eq!(
            tr.points(),
            vec![
                (0.1, 1.0),
                (0.2, -3.0),
                (0.3, 2.0),
                (0.7, 5.0),
                (0.7, 5.0),
                (0.7, 5.0)
            ]
        );
        assert_eq!(tr.range(), (-3.0, 5.0));
    }
}
