//! Newton's matrix and its condensation.
//!
//! A correction solves J Δz̈ = −res with J ≈ ∂res/∂z̈ through Newmark's
//! update (z = z̃ + β_NΔt² z̈, ż = ż̃ + γΔt z̈). J keeps each link's
//! elastic part exact and constant,
//!
//!   E = (1 + γΔtα) M + (γΔtβ + β_NΔt²) K,
//!
//! factorised once per link over its interior coordinates (`Part::new`),
//! and the exact rigid-body and hub part D over ξ = (φ, p_A, v_A, p_B):
//! the crank's J_O + 2 jᵀq + qᵀMq (+ γΔt c_φ) and its couplings s̄, the
//! rod's T_hᵀ M_h T_h over (aₓ, a_y, ψ̈, p̈_B) with T_h the rows of
//! A(ψ)ᵀ J_R, J_ψ and p̈_B, and the slider's γΔt c_x ∂x_B/∂ξ ∂x_B/∂ξᵀ.
//! Each link couples its interior to the hub through columns U (its
//! inertia couplings s̄, S̄ and its E over the hub coordinates) with hub
//! coefficients C. Condensing the interiors (Γ = Uᵀ E⁻¹ U, t = Uᵀ E⁻¹ r,
//! [`crate::solver::condensed`]) leaves the 4 × 4 system
//!
//!   (D − Σ Cᵀ Γ C) Δξ = s − Σ Cᵀ t,
//!
//! and the interiors follow by Δ = E⁻¹ r − (E⁻¹U) C Δξ. Left out of J are
//! the velocity terms, the geometric stiffness and the hub geometry's
//! derivatives; the residual is exact, so they set the contraction (the
//! test below measures it), not the result.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use super::body::{Body, Frame};
use super::hub::Hub;
use super::residual::quad_mass;
use super::{Coupled, Part};
use crate::fem::band::NotPositiveDefinite;
use crate::fem::beam::effective;
use crate::fem::link::{Kind, LinkLayout};
use crate::solver::condensed::Condensed;
use crate::solver::dense::ldlt_solve;

impl Part {
    /// The link's condensation: interior E, the hub coordinates it holds
    /// (`hub(node, component)`), and extra coupling columns `extra` (each a
    /// vector over the link's coordinates) before the boundary columns;
    /// with `dm` (over the link's coordinates, row-major), E + ΔM.
    pub(super) fn new(
        body: Body,
        offset: usize,
        hub: impl Fn(usize, usize) -> bool,
        frame: Frame,
        (cm, ck): (f64, f64),
        extra: &[&[f64]],
        dm: Option<Vec<f64>>,
    ) -> Result<Self, NotPositiveDefinite> {
        let last = body.elements;
        let layout = LinkLayout::new(last, |node, c| {
            if frame.holds(node, c, last) {
                Kind::Fixed
            } else if hub(node, c) {
                Kind::Boundary
            } else {
                Kind::Interior
            }
        });
        let mut part = layout.assemble(&effective(&body.m_e, &body.k_e, cm, ck));
        let zi = |d: usize| offset + body.coord[d];
        let interior: Vec<usize> = layout.interior().iter().map(|&d| zi(d)).collect();
        let boundary: Vec<usize> = layout.boundary().iter().map(|&d| zi(d)).collect();
        let ni = interior.len();
        let nb = boundary.len();
        let mut e_bb = part.bb;
        // The tip's point mass sits on the hub coordinate p_B.
        for (i, &d) in layout.boundary().iter().enumerate() {
            if body.coord[d] == body.tip_p {
                e_bb[i * nb + i] += cm * body.tip_mass;
            }
        }
        if let Some(dm) = &dm {
            // ΔM is dense over the link: the interior band becomes full.
            let n = body.n;
            let at = |a: usize, b: usize| dm[body.coord[a] * n + body.coord[b]];
            let (int, bnd) = (layout.interior(), layout.boundary());
            let mut ii = crate::fem::band::SymBand::new(ni, ni.saturating_sub(1));
            for p in 0..ni {
                for q in 0..=p {
                    // get is 0 outside the old band.
                    ii.add(p, q, part.ii.get(p, q) + at(int[p], int[q]));
                }
            }
            part.ii = ii;
            for (q, &bq) in bnd.iter().enumerate() {
                for (p, &ip) in int.iter().enumerate() {
                    part.ib[q * ni + p] += at(ip, bq);
                }
                for (p, &bp) in bnd.iter().enumerate() {
                    e_bb[p * nb + q] += at(bp, bq);
                }
            }
        }
        let k = extra.len() + nb;
        let mut u = Vec::with_capacity(ni * k);
        for col in extra {
            u.extend(layout.interior().iter().map(|&d| col[body.coord[d]]));
        }
        u.extend_from_slice(&part.ib);
        let cond = Condensed::new(part.ii, &u, k)?;
        let n = body.n;
        let dm_rows: Vec<usize> = dm.as_ref().map_or(Vec::new(), |dm| {
            (0..n)
                .filter(|&i| dm[i * n..(i + 1) * n].iter().any(|&v| v != 0.0))
                .collect()
        });
        let dm_sub = dm.as_ref().map_or(Vec::new(), |dm| {
            let r = &dm_rows;
            (0..r.len() * r.len())
                .map(|k| dm[r[k / r.len()] * n + r[k % r.len()]])
                .collect()
        });
        Ok(Part {
            body,
            offset,
            interior,
            boundary,
            e_bb,
            cond,
            dm_rows,
            dm_sub,
            ri: vec![0.0; ni],
            t: vec![0.0; k],
            c: vec![0.0; k],
        })
    }
}

impl Coupled {
    /// Newton's correction Δz̈ = −J⁻¹ res (in `res`), with the matrix of
    /// the module documentation at the hub geometry `hub`.
    pub(super) fn correct(&mut self, hub: &Hub) -> Result<(), NotPositiveDefinite> {
        // ∂ż/∂z̈: γΔt (generalized-α: γ′Δt).
        let gdt = self.scheme.gains(self.dt).1;
        let z = &self.zn;
        // Right-hand sides r = −res of both interiors, condensed.
        for part in [&mut self.crank, &mut self.rod] {
            for (ri, &zi) in part.ri.iter_mut().zip(&part.interior) {
                *ri = -self.res[zi];
            }
            part.cond.solve_core(&mut part.ri, &mut part.t);
        }
        // The hub matrix D and right-hand side s = −res_ξ.
        let mut d = [[0.0; 4]; 4];
        let mut s = self.hub_at.map(|i| -self.res[i]);
        let cb = &self.crank.body;
        let qc = self.crank.coords(z);
        let jq = cb.j0 + 2.0 * dot(&cb.j, qc) + quad_mass(cb, qc);
        // The velocity terms (∂res/∂ż γΔt, e.g. the rigid mechanism's
        // J′φ̇ γΔt) are left out of the matrix: adding J′φ̇ γΔt from the rigid
        // mechanism alone was tried and slows the contraction (the error
        // after two iterations grows from ~1e-9 to ~3e-8 of φ at 1 s, n_rod
        // = 8), since the hub's own velocity terms are not in it. The
        // residual is exact, so only the rate of convergence is at stake.
        d[0][0] += jq + gdt * self.load.crank_viscous;
        let (pa, va) = (self.hub_at[1] - 1, self.hub_at[2] - 1);
        d[0][1] += cb.s[pa];
        d[0][2] += cb.s[va];
        d[1][0] += cb.s[pa];
        d[2][0] += cb.s[va];
        for i in 0..2 {
            for j in 0..2 {
                d[1 + i][1 + j] += self.crank.e_bb[i * 2 + j];
            }
        }
        // The rod: T_hᵀ M_h T_h over (aₓ, a_y, ψ̈, p̈_B).
        let rb = &self.rod.body;
        let pb = self.hub_at[3] - self.rod.offset;
        let [sx, sy] = self.fr.s;
        let jr = self.fr.j;
        let mh = [
            [rb.mass, 0.0, -sy, rb.sbar_a[pb]],
            [0.0, rb.mass, sx, rb.sbar_t[pb]],
            [-sy, sx, jr, rb.s[pb]],
            [rb.sbar_a[pb], rb.sbar_t[pb], rb.s[pb], self.rod.e_bb[0]],
        ];
        // Rows of T_h: a = A(ψ)ᵀ J_R, ψ̈ = J_ψ, p̈_B.
        let mut th = [[0.0; 4]; 4];
        for k in 0..4 {
            let a = hub.to_rod([hub.jr[0][k], hub.jr[1][k]]);
            th[0][k] = a[0];
            th[1][k] = a[1];
            th[2][k] = hub.jpsi[k];
        }
        th[3][3] = 1.0;
        let mut mt = [[0.0; 4]; 4];
        for i in 0..4 {
            for k in 0..4 {
                mt[i][k] = (0..4).map(|j| mh[i][j] * th[j][k]).sum();
            }
        }
        let cs = self.load.slider_viscous * gdt;
        for i in 0..4 {
            for k in 0..4 {
                d[i][k] +=
                    (0..4).map(|j| th[j][i] * mt[j][k]).sum::<f64>() + cs * hub.jxb[i] * hub.jxb[k];
            }
        }
        // Condensation: crank columns (s̄, E_pA, E_vA) ↔ (φ, p_A, v_A);
        // rod columns (S̄ₐ, S̄ₜ, s̄, E_pB) ↔ rows of T_h.
        let cc: [[f64; 4]; 3] = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let cr: [[f64; 4]; 4] = th;
        schur(&mut d, &mut s, &self.crank.cond, &cc, &self.crank.t);
        schur(&mut d, &mut s, &self.rod.cond, &cr, &self.rod.t);
        let prescribed = self.options.drive.is_some();
        if prescribed {
            // φ̈ is imposed: no correction of it.
            for k in 1..4 {
                d[k][0] = 0.0;
                d[0][k] = 0.0;
            }
            d[0][0] = 1.0;
            s[0] = 0.0;
        }
        ldlt_solve(&mut d, &mut s)?;
        let dxi = s;
        for (k, &i) in self.hub_at.iter().enumerate() {
            self.res[i] = dxi[k];
        }
        // The interiors: Δ = E⁻¹ r − (E⁻¹U) C Δξ.
        for (part, c) in [(&mut self.crank, &cc[..]), (&mut self.rod, &cr[..])] {
            for (cj, row) in part.c.iter_mut().zip(c) {
                *cj = row.iter().zip(&dxi).map(|(a, b)| a * b).sum();
            }
            part.cond.back_substitute(&mut part.ri, &part.c);
            for (&zi, &v) in part.interior.iter().zip(&part.ri) {
                self.res[zi] = v;
            }
        }
        Ok(())
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// D −= Cᵀ Γ C and s −= Cᵀ t for a link's condensation, C (k × 4) the
/// hub coefficients of its k coupling columns.
fn schur(d: &mut [[f64; 4]; 4], s: &mut [f64; 4], cond: &Condensed, c: &[[f64; 4]], t: &[f64]) {
    let k = cond.columns();
    debug_assert_eq!(c.len(), k);
    for i in 0..k {
        for a in 0..4 {
            s[a] -= c[i][a] * t[i];
        }
    }
    // D −= Cᵀ (Γ C): Γ C first (k × k × 4), then the rows of C that are
    // not zero (the crank's C is a selection).
    let mut gc = [[0.0; 4]; 4];
    for (i, row) in gc.iter_mut().enumerate().take(k) {
        for j in 0..k {
            let g = cond.gram(i, j);
            for b in 0..4 {
                row[b] += g * c[j][b];
            }
        }
    }
    for i in 0..k {
        for a in 0..4 {
            let ca = c[i][a];
            if ca != 0.0 {
                for b in 0..4 {
                    d[a][b] -= ca * gc[i][b];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::DMatrix;

    use super::super::residual::Which;
    use super::Coupled;
    use crate::model::{Formulation, ModelConfig};
    use crate::solver::newmark::Newmark;

    /// The spectral radius of the Newton iteration's error map,
    /// I − J⁻¹ J_fd, at the committed state (iterate z̈ = the committed
    /// z̈): J⁻¹ by `correct` on unit residuals, J_fd the exact Jacobian of
    /// the residual in z̈ (z = z̃ + β_NΔt² z̈, ż = ż̃ + γΔt z̈) by central
    /// differences. Returns the radius and φ̇.
    fn contraction(c: &mut Coupled, command: f64) -> (f64, f64) {
        let n = c.z.len();
        let Newmark { gamma, beta, .. } = c.scheme;
        let dt = c.dt;
        for i in 0..n {
            c.zt[i] = c.z[i] + dt * c.zd[i] + (0.5 - beta) * dt * dt * c.zdd[i];
            c.zdt[i] = c.zd[i] + (1.0 - gamma) * dt * c.zdd[i];
        }
        let at = |c: &mut Coupled, zdd: &[f64]| {
            c.zddn.copy_from_slice(zdd);
            for i in 0..n {
                c.zn[i] = c.zt[i] + beta * dt * dt * zdd[i];
                c.zdn[i] = c.zdt[i] + gamma * dt * zdd[i];
            }
            c.residual(Which::New, command).unwrap()
        };
        let base = c.zdd.clone();
        let mut exact = DMatrix::zeros(n, n);
        for j in 0..n {
            let h = 1e-4 * base[j].abs().max(1.0);
            let mut side = |sign: f64| {
                let mut x = base.clone();
                x[j] += sign * h;
                at(c, &x);
                c.res.clone()
            };
            let (plus, minus) = (side(1.0), side(-1.0));
            for i in 0..n {
                exact[(i, j)] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
        let mut inverse = DMatrix::zeros(n, n);
        for j in 0..n {
            let hub = at(c, &base);
            c.res.fill(0.0);
            c.res[j] = -1.0;
            c.correct(&hub).unwrap();
            for i in 0..n {
                inverse[(i, j)] = c.res[i];
            }
        }
        let map = DMatrix::identity(n, n) - inverse * exact;
        let radius = map
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        (radius, c.zd[0])
    }

    /// The Newton matrix against the residual's own Jacobian, on the
    /// paper's mechanism driven by commands. At rest and unloaded every
    /// term it leaves out vanishes (velocity terms, geometric stiffness,
    /// the hub geometry's derivatives, S̃q), so it is the exact Jacobian:
    /// measured 2e-15, bound 1e-10 (the differences' round-off). Moving,
    /// the error contracts per iteration by the documented 10⁻³ or
    /// better; the omissions grow with the motion: measured 8.4e-7 one
    /// tick into 0.01 N·m from rest (φ̇ 0.008 rad/s), 6.0e-6 after 100
    /// ticks of it (0.69 rad/s), 3.8e-5 after 300 ticks of the 1.6-Hz
    /// sine of `examples/ticks ... smooth` (4.1 rad/s), the velocity
    /// terms' φ̇γΔt relative to the mass.
    #[test]
    fn newton_matrix_is_exact_at_rest_and_contracts_moving() {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.formulation = crate::model::config::FormulationKind::Coupled;
                r.torque.source = crate::model::config::TorqueSource::Command;
            })
            .unwrap();
        let run = |ticks: usize, command: &dyn Fn(usize) -> f64| {
            let mut c = Coupled::new(&cfg).unwrap();
            let mut k = 0u64;
            for tick in 0..ticks {
                for _ in 0..100 {
                    k += 1;
                    c.step(k as f64 * c.dt, command(tick)).unwrap();
                }
            }
            contraction(&mut c, command(ticks))
        };
        let (rest, w_rest) = run(3, &|_| 0.0);
        let (turning, w_turning) = run(300, &|k| 0.05 * (k as f64 * 0.01).sin());
        eprintln!("contraction {rest:.2e} at rest, {turning:.2e} at {w_turning:.2} rad/s");
        assert_eq!(w_rest, 0.0, "unloaded, the mechanism stays at rest");
        assert!(rest < 1e-10, "contraction {rest:e} at rest");
        assert!(w_turning.abs() > 2.0, "the crank turns: {w_turning} rad/s");
        assert!(turning < 1e-3, "contraction {turning:e} while turning");
    }
}
