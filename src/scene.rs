//! The mechanism as it is drawn: the frames of its three moving joints,
//! the links' sizes, and the deformed links as polylines through the beam
//! elements' own shape functions. One source for the URDF, /tf, the RViz
//! markers, the Foxglove scene and `flexcrank animate`.
//!
//! **Frames** (the URDF's tree, the loop cut at B): `crank_link` turns
//! about z at O by φ; `rod_link` sits at the crank pin (r, 0) of
//! `crank_link`, turned by ψ − φ; `slider_link` slides along x on the line
//! y = e, at x_B. So `rod_link`'s origin is the rigid pin r(cos φ, sin φ)
//! and its x axis the rod's direction ψ.
//!
//! **Deformed links**, in the link frames, elastic part magnified by
//! `scale`. Between nodes the axial displacement is linear and the
//! transverse one the cubic Hermite of eq. 5 through the nodal values and
//! rotations, evaluated at `per_element` + 1 points per element:
//!
//! ```text
//! point(s) = (s + scale·p(s), scale·v(s)),    ε(s) = v″(s)·D/2
//! ```
//!
//! (ε: the bending strain at the outer fibre of the tube of diameter D).
//! The crank is drawn with its own displacements p, v, θ (its frame is
//! the rigid crank; both formulations hold it at O). The rod is drawn
//! relative to its chord A–B, so that its ends sit on the joints:
//!
//! ```text
//! p_rel = p − p_A − (p_B − p_A) s/l,   v_rel = v − v_A − (v_B − v_A) s/l,
//! θ_rel = θ − (v_B − v_A)/l
//! ```
//!
//! and the midspan point's offset from the chord is exactly `scale ·
//! mid_defl` (the midspan is a node: n_rod is even). In the coupled model
//! the rod's frame is already its chord (v_A = v_B = 0), and the rod
//! starts at the deflected crank tip, which lies off `rod_link`'s origin
//! (the rigid pin) by the crank tip's elastic deflection, a few µm.

use crate::fem::beam::{curvature_row, shape};
use crate::fem::mesh::Link;
use crate::model::{ModelConfig, NodeInfo, State};
use crate::section::Tube;

/// A frame in the plane: origin, and angle from the parent's x axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Planar {
    /// Origin x, m.
    pub x: f64,
    /// Origin y, m.
    pub y: f64,
    /// Rotation about z, rad.
    pub yaw: f64,
}

impl Planar {
    /// `child` (given in this frame) in this frame's parent.
    pub fn then(&self, child: &Planar) -> Planar {
        let (s, c) = self.yaw.sin_cos();
        Planar {
            x: self.x + c * child.x - s * child.y,
            y: self.y + s * child.x + c * child.y,
            yaw: self.yaw + child.yaw,
        }
    }

    /// A point of this frame in the parent.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }
}

/// The three moving joints of the URDF: each child frame in its parent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Joints {
    /// `crank_link` in `base_link`: (0, 0, φ).
    pub crank: Planar,
    /// `rod_link` in `crank_link`: (r, 0, ψ − φ).
    pub rod: Planar,
    /// `slider_link` in `base_link`: (x_B, e, 0).
    pub slider: Planar,
}

impl Joints {
    /// The joints at a state.
    pub fn at(st: &State, g: &Geometry) -> Self {
        Joints {
            crank: Planar {
                x: 0.0,
                y: 0.0,
                yaw: st.phi,
            },
            rod: Planar {
                x: g.crank_length,
                y: 0.0,
                yaw: st.psi - st.phi,
            },
            slider: Planar {
                x: st.slider_x,
                y: g.offset,
                yaw: 0.0,
            },
        }
    }

    /// `rod_link` in `base_link`.
    pub fn rod_in_base(&self) -> Planar {
        self.crank.then(&self.rod)
    }
}

/// Sizes of the picture, from the config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Crank length r, m.
    pub crank_length: f64,
    /// Rod length l, m.
    pub rod_length: f64,
    /// Slider offset e, m.
    pub offset: f64,
    /// The crank's outer diameter, m: of the tube with its area and
    /// second moment ([`Tube::from_section`]).
    pub crank_diameter: f64,
    /// The rod's outer diameter, m.
    pub rod_diameter: f64,
    /// Edge of the slider, drawn as a cube of its mass in the rod's material, m.
    pub slider_edge: f64,
    /// Height of the rod and the slider above the crank's plane, m (the
    /// links lie side by side, as they are built).
    pub rod_z: f64,
}

impl Geometry {
    /// The picture of a checked config.
    pub fn new(cfg: &ModelConfig) -> Self {
        // A checked config has finite, positive sections; 1 cm stands in
        // should that ever not hold (a picture, not a result).
        let outer =
            |a: f64, i: f64| Tube::from_section(a, i).map_or(0.01, |t| 1e-3 * t.outer_diameter_mm);
        let crank_diameter = outer(cfg.crank.area, cfg.crank.second_moment);
        let rod_diameter = outer(cfg.rod.area, cfg.rod.second_moment);
        let slider_edge = (cfg.slider.mass / cfg.rod.density).cbrt();
        Geometry {
            crank_length: cfg.crank.length,
            rod_length: cfg.rod.length,
            offset: cfg.slider.offset,
            crank_diameter,
            rod_diameter,
            slider_edge,
            rod_z: 0.5 * (crank_diameter + rod_diameter),
        }
    }

    /// A link's outer diameter, m.
    pub fn diameter(&self, link: Link) -> f64 {
        match link {
            Link::Crank => self.crank_diameter,
            Link::Rod => self.rod_diameter,
        }
    }

    /// A link's height above the crank's plane, m.
    pub fn z(&self, link: Link) -> f64 {
        match link {
            Link::Crank => 0.0,
            Link::Rod => self.rod_z,
        }
    }
}

/// One deformed link: points in its link frame and the bending strain there.
#[derive(Debug, Clone, PartialEq)]
pub struct Strip {
    /// Which link.
    pub link: Link,
    /// Points (x, y) in the link frame, m, elastic part magnified.
    pub points: Vec<[f64; 2]>,
    /// Bending strain at the outer fibre at each point (not magnified).
    pub strain: Vec<f64>,
    /// Points per element (the strip has elements · this + 1 points).
    pub per_element: usize,
    /// Which entries of the state's node list are this link's, in order.
    nodes: std::ops::Range<usize>,
    /// Element lengths, m.
    h: f64,
}

/// Both links deformed, refreshed in place (no allocation after `new`).
#[derive(Debug, Clone, PartialEq)]
pub struct Deformed {
    /// The crank.
    pub crank: Strip,
    /// The rod.
    pub rod: Strip,
}

impl Strip {
    fn new(link: Link, nodes: &[NodeInfo], per_element: usize) -> Self {
        let first = nodes.iter().position(|n| n.link == link).unwrap_or(0);
        let count = nodes[first..].iter().take_while(|n| n.link == link).count();
        let elements = count.saturating_sub(1).max(1);
        let h = if count >= 2 {
            nodes[first + 1].s - nodes[first].s
        } else {
            0.0
        };
        let per_element = per_element.max(1);
        let n = elements * per_element + 1;
        Strip {
            link,
            points: vec![[0.0; 2]; n],
            strain: vec![0.0; n],
            per_element,
            nodes: first..first + count,
            h,
        }
    }

    /// The point index of node `k` of the link (0 = its first node).
    pub fn node_point(&self, k: usize) -> usize {
        k * self.per_element
    }

    fn update(&mut self, st: &State, half_depth: f64, scale: f64) {
        let nodes = &st.nodes[self.nodes.clone()];
        let Some((first, last)) = nodes.first().zip(nodes.last()) else {
            return;
        };
        let n_el = nodes.len() - 1;
        let len = self.h * n_el as f64;
        // The rod relative to its chord; the crank as it is.
        let (pa, dp, va, dv) = match self.link {
            Link::Crank => (0.0, 0.0, 0.0, 0.0),
            Link::Rod => (
                first.axial,
                last.axial - first.axial,
                first.transverse,
                last.transverse - first.transverse,
            ),
        };
        let rel = |k: usize| {
            let s = k as f64 * self.h;
            let f = if len > 0.0 { s / len } else { 0.0 };
            let d = &nodes[k];
            (
                d.axial - pa - dp * f,
                d.transverse - va - dv * f,
                d.theta - if len > 0.0 { dv / len } else { 0.0 },
            )
        };
        let m = self.per_element;
        for e in 0..n_el {
            let (p1, v1, t1) = rel(e);
            let (p2, v2, t2) = rel(e + 1);
            let dofs = [p1, v1, t1, p2, v2, t2];
            let last_elem = e + 1 == n_el;
            for j in 0..m + usize::from(last_elem) {
                let xi = j as f64 / m as f64;
                let (na, nt) = shape(xi, self.h);
                let kr = curvature_row(xi, self.h);
                let dot = |row: &[f64; 6]| row.iter().zip(&dofs).map(|(a, b)| a * b).sum::<f64>();
                let s = (e as f64 + xi) * self.h;
                let i = e * m + j;
                self.points[i] = [s + scale * dot(&na), scale * dot(&nt)];
                self.strain[i] = dot(&kr) * half_depth;
            }
        }
    }

    /// The largest |bending strain| along the strip.
    pub fn max_strain(&self) -> f64 {
        self.strain.iter().fold(0.0, |m, e| m.max(e.abs()))
    }
}

impl Deformed {
    /// Strips for a mesh (`nodes`: the engine's node list, crank then
    /// rod), `per_element` points per element (at least 1).
    pub fn new(nodes: &[NodeInfo], per_element: usize) -> Self {
        Deformed {
            crank: Strip::new(Link::Crank, nodes, per_element),
            rod: Strip::new(Link::Rod, nodes, per_element),
        }
    }

    /// Both links at `st`, the elastic part magnified by `scale`.
    pub fn update(&mut self, st: &State, g: &Geometry, scale: f64) {
        self.crank.update(st, 0.5 * g.diameter(Link::Crank), scale);
        self.rod.update(st, 0.5 * g.diameter(Link::Rod), scale);
    }
}

/// The URDF's fixed frame.
pub const BASE_FRAME: &str = "base_link";
/// The crank's frame (turns by φ about z at O).
pub const CRANK_FRAME: &str = "crank_link";
/// The rod's frame (at the crank pin, along the rod).
pub const ROD_FRAME: &str = "rod_link";
/// The slider's frame (at B).
pub const SLIDER_FRAME: &str = "slider_link";

/// Points drawn per beam element by the live pictures: 8 keeps the
/// Hermite cubic smooth on screen.
pub const POINTS_PER_ELEMENT: usize = 8;

/// The live pictures of a run (RViz markers, the Foxglove scene): when
/// one is due and the colour scale it is drawn on.
///
/// Picture k is due at the first state with t ≥ k / rate, in simulated
/// time, so a run faster or slower than real time draws the same
/// pictures. The colour scale runs from 0 to the largest |ε| drawn since
/// the start; a state earlier than the last one seen is a reset and
/// starts both over.
#[derive(Debug, Clone)]
pub struct Pictures {
    geometry: Geometry,
    deformed: Deformed,
    scale: f64,
    rate: f64,
    /// Index of the last picture sent, ⌊t · rate⌋; None before the first.
    last: Option<u64>,
    /// The largest |ε| drawn since the start or the last reset.
    strain_peak: f64,
    /// Simulation time of the last state seen.
    time: f64,
}

impl Pictures {
    /// Pictures of `cfg` on a mesh with these nodes, `rate` per simulated
    /// second, the elastic part magnified by `scale`.
    pub fn new(cfg: &ModelConfig, nodes: &[NodeInfo], scale: f64, rate: f64) -> Self {
        Pictures {
            geometry: Geometry::new(cfg),
            deformed: Deformed::new(nodes, POINTS_PER_ELEMENT),
            scale,
            rate,
            last: None,
            strain_peak: 0.0,
            time: 0.0,
        }
    }

    /// The sizes drawn.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Whether a picture is due at `st` (and if so, counts it as sent).
    pub fn due(&mut self, st: &State) -> bool {
        if st.time < self.time {
            self.last = None;
            self.strain_peak = 0.0;
        }
        self.time = st.time;
        // The 1e-9 keeps a state that lands on k / rate from rounding below it.
        let k = (st.time * self.rate + 1e-9).floor() as u64;
        if self.last.is_some_and(|l| l >= k) {
            return false;
        }
        self.last = Some(k);
        true
    }

    /// Deforms the links to `st` (see [`Pictures::deformed`]) and widens
    /// the colour scale; returns its top, |ε|.
    pub fn draw(&mut self, st: &State) -> f64 {
        self.deformed.update(st, &self.geometry, self.scale);
        self.strain_peak = self
            .strain_peak
            .max(self.deformed.crank.max_strain())
            .max(self.deformed.rod.max_strain());
        self.strain_peak
    }

    /// The links as last drawn.
    pub fn deformed(&self) -> &Deformed {
        &self.deformed
    }

    /// The label: the magnification and the colour scale as last drawn.
    pub fn label(&self) -> String {
        format!(
            "elastic deflection x{}; colour: |bending strain| 0 to {:.3} micro",
            self.scale,
            self.strain_peak * 1e6
        )
    }
}

/// A colour map for values in [0, 1] (clamped): dark blue through teal and
/// green to yellow, the perceptually ordered stops of matplotlib's viridis.
pub fn colour(t: f64) -> [f32; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.267, 0.005, 0.329],
        [0.229, 0.322, 0.546],
        [0.128, 0.567, 0.551],
        [0.369, 0.789, 0.383],
        [0.993, 0.906, 0.144],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } as f32;
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (1.0 - f) * a[k] + f * b[k])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::FormulationKind;
    use crate::sim::Simulator;

    fn run(formulation: FormulationKind, steps: u64) -> (Simulator, Geometry) {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.formulation = formulation;
                r.mesh.n_rod = 4;
            })
            .unwrap();
        let mut sim = Simulator::new(&cfg).unwrap();
        sim.advance(steps, 0.0).unwrap();
        let g = Geometry::new(sim.config());
        (sim, g)
    }

    /// The rod's strip ends on the joints (the chord), its midspan point is
    /// scale · mid_defl off the chord, and every node point is the node's
    /// displacement (relative to the chord) magnified: the interpolation
    /// passes through the nodes.
    #[test]
    fn rod_strip_sits_on_its_chord_and_shows_mid_defl() {
        for formulation in [FormulationKind::Ked, FormulationKind::Coupled] {
            let (sim, g) = run(formulation, 30_000);
            let st = sim.state();
            let scale = 1000.0;
            let mut d = Deformed::new(sim.node_info(), 8);
            d.update(st, &g, scale);
            let r = &d.rod;
            let (a, b) = (r.points[0], *r.points.last().unwrap());
            let l = g.rod_length;
            assert!(a[0].abs() < 1e-15 && a[1].abs() < 1e-15, "{a:?}");
            assert!((b[0] - l).abs() < 1e-15 && b[1].abs() < 1e-15, "{b:?}");
            let mid = r.points[r.node_point(2)];
            assert!(st.mid_defl.abs() > 1e-6, "{formulation:?}: a deflected rod");
            let err = (mid[1] / scale - st.mid_defl).abs();
            assert!(err <= 1e-12 * st.mid_defl.abs(), "{formulation:?}: {err:e}");
            assert_eq!(r.points.len(), 4 * 8 + 1);
            // The crank's strip starts at O and ends at its tip's deflection.
            let c = &d.crank;
            let tip = st.nodes[sim
                .node_info()
                .iter()
                .filter(|n| n.link == Link::Crank)
                .count()
                - 1];
            let end = *c.points.last().unwrap();
            assert!((end[1] - scale * tip.transverse).abs() < 1e-12);
            assert!((end[0] - g.crank_length - scale * tip.axial).abs() < 1e-12);
        }
    }

    /// Between nodes the strip is the beam's own cubic: for a rod bent into
    /// the exact cubic v = c s²(l − s) (nodal values and slopes of it), the
    /// strip and its strain are that cubic and its curvature at every point.
    #[test]
    fn strip_interpolates_exact_cubics() {
        let (sim, g) = run(FormulationKind::Ked, 1);
        let mut st = sim.state().clone();
        let info = sim.node_info().to_vec();
        let l = g.rod_length;
        let c = 1e-3;
        let v = |s: f64| c * s * s * (l - s);
        let dv = |s: f64| c * (2.0 * s * l - 3.0 * s * s);
        let d2v = |s: f64| c * (2.0 * l - 6.0 * s);
        for (d, n) in st.nodes.iter_mut().zip(&info) {
            if n.link == Link::Rod {
                d.transverse = v(n.s);
                d.theta = dv(n.s);
                d.axial = 1e-6 * n.s;
            }
        }
        let mut dr = Deformed::new(&info, 10);
        dr.update(&st, &g, 1.0);
        let half = 0.5 * g.diameter(Link::Rod);
        for (i, p) in dr.rod.points.iter().enumerate() {
            let s = i as f64 * l / (dr.rod.points.len() - 1) as f64;
            // v(0) = v(l) = 0: the chord is the x axis; p_rel = 0.
            assert!((p[1] - v(s)).abs() < 1e-15, "{i}");
            assert!((p[0] - s).abs() < 1e-15, "{i}");
            assert!((dr.rod.strain[i] - d2v(s) * half).abs() < 1e-13, "{i}");
        }
    }

    /// Composing the joints puts rod_link at the rigid pin, along ψ; the
    /// slider origin is B; the rod's far end is B (rigid kinematics).
    #[test]
    fn joints_compose_to_the_rigid_mechanism() {
        let (sim, g) = run(FormulationKind::Ked, 12_345);
        let st = sim.state();
        let j = Joints::at(st, &g);
        let rod = j.rod_in_base();
        let r = g.crank_length;
        assert!((rod.x - r * st.phi.cos()).abs() < 1e-15);
        assert!((rod.y - r * st.phi.sin()).abs() < 1e-15);
        assert!((rod.yaw - st.psi).abs() < 1e-15);
        let b = rod.apply([g.rod_length, 0.0]);
        assert!((b[0] - st.slider_x).abs() < 1e-12, "{b:?} {}", st.slider_x);
        assert!((b[1] - g.offset).abs() < 1e-12);
    }

    #[test]
    fn colour_map_ends_and_clamps() {
        assert_eq!(colour(0.0), [0.267, 0.005, 0.329]);
        assert_eq!(colour(1.0), [0.993, 0.906, 0.144]);
        assert_eq!(colour(7.0), colour(1.0));
        assert_eq!(colour(f64::NAN), colour(0.0));
    }
}
