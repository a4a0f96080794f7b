//! The links' strength: the largest outer-fibre strain along each link,
//! against its material's yield strain.
//!
//! Between two nodes a link's axial displacement is linear and its
//! transverse displacement the cubic Hermite of eq. 5, so along an element
//! of length h the axial strain is constant and the curvature linear:
//!
//! ```text
//! ε_a = (p₂ − p₁ + ½∫v′² ds) / h,    v″(ξ) = N_t″(ξ) · δ    (fem::beam::curvature_row)
//! ```
//!
//! (ε_a the element's mean membrane strain, the axial force over EA that
//! the coupled model's rod bends under; its ½v′² part is 250 µε at a
//! 4-mm deflection of the paper's rod).
//!
//! At the outer fibre of a tube of outer diameter D (the tube of the
//! link's area and second moment, [`Tube::from_section`]) the strain is
//! ε_a ± v″ D/2, largest in size at an element's end:
//!
//! ```text
//! ε_max = |ε_a| + |v″| D/2.
//! ```
//!
//! The outer fibre of a beam is in uniaxial stress, so the link starts to
//! yield where ε_max reaches ε_y = σ_y / E. The margin 1 − ε_max / ε_y is
//! 1 at rest and 0 at yield. The strains are the elastic model's
//! (small strain, linear material): past yield the model no longer holds,
//! which is why a run stops there.

use std::ops::Range;

use super::config::ModelConfig;
use super::state::{NodeDeflection, NodeInfo, State};
use crate::fem::beam::{curvature_row, slope_row, GAUSS_5};
use crate::fem::mesh::Link;
use crate::section::Tube;

/// One link's data for the check.
#[derive(Debug, Clone, PartialEq)]
struct LinkStrength {
    link: Link,
    /// Its nodes in [`State::nodes`].
    nodes: Range<usize>,
    /// Element length, m.
    h: f64,
    /// Distance of the outer fibre from the neutral axis, D/2, m.
    half_depth: f64,
    /// σ_y / E.
    yield_strain: f64,
}

/// The strength check of a mechanism: built once, evaluated per state.
#[derive(Debug, Clone, PartialEq)]
pub struct Strength {
    links: Vec<LinkStrength>,
}

/// The link nearest its yield in a state, and where.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrainPeak {
    /// The link.
    pub link: Link,
    /// The largest outer-fibre strain along it (size), dimensionless.
    pub strain: f64,
    /// Where: arc length from the link's first node, m.
    pub s: f64,
    /// Its yield strain σ_y / E.
    pub yield_strain: f64,
}

impl StrainPeak {
    /// 1 − ε_max / ε_y: 1 at rest, 0 at yield, negative beyond.
    pub fn margin(&self) -> f64 {
        1.0 - self.strain / self.yield_strain
    }

    /// Whether the link has reached its yield strain (also for a strain
    /// that is not a number).
    pub fn yields(&self) -> bool {
        self.strain >= self.yield_strain || self.strain.is_nan()
    }
}

impl Strength {
    /// The check for a checked config whose outputs report `nodes` (a
    /// formulation's [`NodeInfo`], crank nodes then rod nodes).
    pub fn new(config: &ModelConfig, nodes: &[NodeInfo]) -> Self {
        let links = [(Link::Crank, &config.crank), (Link::Rod, &config.rod)]
            .into_iter()
            .filter_map(|(link, lc)| {
                let first = nodes.iter().position(|n| n.link == link)?;
                let count = nodes[first..].iter().take_while(|n| n.link == link).count();
                let range = first..first + count;
                let h = if count > 1 {
                    nodes[first + 1].s - nodes[first].s
                } else {
                    lc.length
                };
                // A checked config has a positive area and second moment, so
                // a tube exists; a solid section (no bore) is its limit.
                let outer = Tube::from_section(lc.area, lc.second_moment)
                    .map_or((4.0 * lc.area / std::f64::consts::PI).sqrt(), |t| {
                        1e-3 * t.outer_diameter_mm
                    });
                Some(LinkStrength {
                    link,
                    nodes: range,
                    h,
                    half_depth: 0.5 * outer,
                    yield_strain: lc.yield_strength / lc.youngs_modulus,
                })
            })
            .collect();
        Strength { links }
    }

    /// The outer-fibre strain peak of the link nearest its yield, relative
    /// to its yield strain. A strain that is not a number is reported as
    /// such (and [`StrainPeak::yields`]).
    pub fn peak(&self, state: &State) -> StrainPeak {
        let mut worst: Option<StrainPeak> = None;
        for l in &self.links {
            let p = l.peak(state);
            let ratio = |q: &StrainPeak| q.strain / q.yield_strain;
            worst = match worst {
                Some(w) if ratio(&p) <= ratio(&w) || w.strain.is_nan() => Some(w),
                _ => Some(p),
            };
        }
        worst.unwrap_or(StrainPeak {
            link: Link::Rod,
            strain: 0.0,
            s: 0.0,
            yield_strain: f64::INFINITY,
        })
    }
}

impl Strength {
    /// The bending strain at arc length `s` along `link`, on the face the
    /// link's transverse direction n points to (the surface a strain gauge
    /// is bonded to): ε = −v″(s) D/2, the axial strain left out (a gauge
    /// bridge that compensates it). At a node between two elements the
    /// two elements' curvatures are averaged (a gauge's grid spans both).
    /// `None` if the link is not meshed or `s` is off it.
    pub fn bending_strain(&self, state: &State, link: Link, s: f64) -> Option<f64> {
        let l = self.links.iter().find(|l| l.link == link)?;
        let nodes = &state.nodes[l.nodes.clone()];
        let elements = nodes.len().checked_sub(1)?;
        let x = s / l.h;
        if !(0.0..=elements as f64).contains(&x) {
            return None;
        }
        let curvature = |e: usize, xi: f64| curvature(nodes[e], nodes[e + 1], xi, l.h);
        // Within round-off of a node: the node.
        let k = x.round();
        let kappa = if (x - k).abs() < 1e-9 {
            let k = k as usize;
            match (k, k == elements) {
                (0, _) => curvature(0, 0.0),
                (_, true) => curvature(k - 1, 1.0),
                _ => 0.5 * (curvature(k - 1, 1.0) + curvature(k, 0.0)),
            }
        } else {
            let e = (x.floor() as usize).min(elements - 1);
            curvature(e, x - e as f64)
        };
        Some(-kappa * l.half_depth)
    }
}

/// The element's DOFs (p₁, v₁, θ₁, p₂, v₂, θ₂) between nodes a and b.
fn dofs(a: NodeDeflection, b: NodeDeflection) -> [f64; 6] {
    [
        a.axial,
        a.transverse,
        a.theta,
        b.axial,
        b.transverse,
        b.theta,
    ]
}

/// The curvature v″ at ξ of the element of length h between nodes a and b.
fn curvature(a: NodeDeflection, b: NodeDeflection, xi: f64, h: f64) -> f64 {
    let d = dofs(a, b);
    curvature_row(xi, h)
        .iter()
        .zip(&d)
        .map(|(r, d)| r * d)
        .sum()
}

/// The element's mean membrane strain (p₂ − p₁ + ½∫v′² ds)/h (Gauss
/// quadrature, exact for the cubic's slope squared).
fn membrane_strain(a: NodeDeflection, b: NodeDeflection, h: f64) -> f64 {
    let d = dofs(a, b);
    let stretch: f64 = GAUSS_5
        .iter()
        .map(|&(xi, w)| {
            let slope: f64 = slope_row(xi, h).iter().zip(&d).map(|(r, d)| r * d).sum();
            0.5 * w * h * slope * slope
        })
        .sum();
    (b.axial - a.axial + stretch) / h
}

impl LinkStrength {
    /// The largest |ε_a| + |v″| D/2 over the element ends of this link.
    fn peak(&self, state: &State) -> StrainPeak {
        let nodes = &state.nodes[self.nodes.clone()];
        let mut best = StrainPeak {
            link: self.link,
            strain: 0.0,
            s: 0.0,
            yield_strain: self.yield_strain,
        };
        for (e, pair) in nodes.windows(2).enumerate() {
            let (a, b) = (pair[0], pair[1]);
            let axial = membrane_strain(a, b, self.h).abs();
            for end in [0.0, 1.0] {
                let k = curvature(a, b, end, self.h);
                let strain = axial + k.abs() * self.half_depth;
                // A NaN, once seen, is the peak.
                if strain.is_nan() || (!best.strain.is_nan() && strain > best.strain) {
                    best.strain = strain;
                    best.s = (e as f64 + end) * self.h;
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Simulator;

    /// A state of the paper's mesh whose rod is bent to a constant
    /// curvature κ and stretched uniformly by ε₀: v = κs²/2, θ = κs,
    /// p = ε₀s (a quadratic, which the Hermite cubic holds exactly). The
    /// outer-fibre strain is then ε₀ + κ D/2 everywhere, D the tube's of
    /// the rod's area A and second moment I: D² + d² = 16I/A and
    /// D² − d² = 4A/π, so D² = 8I/A + 2A/π. The slope κs adds its
    /// membrane strain, on the last element [l − h, l] ½κ²(l³ − (l − h)³)/(3h).
    #[test]
    fn uniform_bending_and_stretch_give_the_beam_formula() {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| r.mesh.n_rod = 4)
            .unwrap();
        let sim = Simulator::new(&cfg).unwrap();
        let mut st = sim.state().clone();
        let (kappa, eps0) = (0.02, 3e-5);
        for (d, info) in st.nodes.iter_mut().zip(sim.node_info()) {
            *d = if info.link == Link::Rod {
                let s = info.s;
                NodeDeflection {
                    axial: eps0 * s,
                    transverse: 0.5 * kappa * s * s,
                    theta: kappa * s,
                    ..NodeDeflection::default()
                }
            } else {
                NodeDeflection::default()
            };
        }
        let strength = Strength::new(&cfg, sim.node_info());
        let peak = strength.peak(&st);
        let (a, i) = (cfg.rod.area, cfg.rod.second_moment);
        let d = (8.0 * i / a + 2.0 * a / std::f64::consts::PI).sqrt();
        let (l, h) = (cfg.rod.length, cfg.rod.length / 4.0);
        let stretch = 0.5 * kappa * kappa * (l.powi(3) - (l - h).powi(3)) / (3.0 * h);
        let want = eps0 + stretch + kappa * d / 2.0;
        assert_eq!(peak.link, Link::Rod);
        // Round-off of the curvature's differences of nodal values.
        assert!(
            (peak.strain - want).abs() < 1e-9 * want,
            "{} against {want}",
            peak.strain
        );
        // 6061-T6 by default: 276 MPa over the paper's 71 GPa.
        assert!((peak.yield_strain - 276e6 / 0.71e11).abs() < 1e-15);
        assert!((peak.margin() - (1.0 - want / peak.yield_strain)).abs() < 1e-9);
        assert!(!peak.yields());
    }

    /// The gauge's strain on the same constant-curvature state: −κ D/2 at
    /// every point (the axial part left out), at nodes and between them;
    /// off the rod, none.
    #[test]
    fn bending_strain_is_the_curvature_times_the_fibre_distance() {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| r.mesh.n_rod = 4)
            .unwrap();
        let sim = Simulator::new(&cfg).unwrap();
        let mut st = sim.state().clone();
        let kappa = 0.02;
        for (d, info) in st.nodes.iter_mut().zip(sim.node_info()) {
            if info.link == Link::Rod {
                let s = info.s;
                *d = NodeDeflection {
                    axial: 1e-5 * s,
                    transverse: 0.5 * kappa * s * s,
                    theta: kappa * s,
                    ..NodeDeflection::default()
                };
            }
        }
        let strength = Strength::new(&cfg, sim.node_info());
        let (a, i) = (cfg.rod.area, cfg.rod.second_moment);
        let d = (8.0 * i / a + 2.0 * a / std::f64::consts::PI).sqrt();
        for s in [0.0, 0.05, 0.1, 0.2, 0.2999, 0.4] {
            let e = strength.bending_strain(&st, Link::Rod, s).unwrap();
            assert!(
                (e + kappa * d / 2.0).abs() < 1e-9 * kappa * d,
                "at {s}: {e}"
            );
        }
        assert!(strength.bending_strain(&st, Link::Rod, 0.41).is_none());
    }

    /// At rest nothing is strained; a NaN in a node yields (no finite
    /// margin can be claimed for it).
    #[test]
    fn rest_has_full_margin_and_nan_yields() {
        let cfg = ModelConfig::paper_max_stiffness();
        let sim = Simulator::new(&cfg).unwrap();
        let strength = Strength::new(&cfg, sim.node_info());
        let mut st = sim.state().clone();
        assert_eq!(strength.peak(&st).margin(), 1.0);
        let last = st.nodes.len() - 1;
        st.nodes[last].theta = f64::NAN;
        assert!(strength.peak(&st).yields());
    }
}
