//! The KED time step by static condensation: eq. 6 integrated by Newmark's
//! average-acceleration rule (as [`crate::solver::newmark`] does it on the
//! assembled system), solved link by link in the links' own frames.
//!
//! In a link's frame its element matrices never change; eq. 4 only
//! rotates them into the global frame. So each link's effective matrix
//! S = (1 + γΔtα) M + (γΔtβ + β_NΔt²) K is assembled once in its frame and
//! split into boundary DOFs, the translations (p, v) of the joint nodes A
//! and B, and interior DOFs, all the others (factorised once). A joint's
//! rotation θ is the same number in every frame, and at the pin each link
//! has its own, so it is interior too: only the translations need the
//! configuration. Condensing the interior gives each link a constant
//! boundary matrix Ŝ = S_bb − S_bI S_II⁻¹ S_Ib; a step rotates those into
//! the global joint DOFs (u_A, w_A, u_B; w_B is held by the guide), adds
//! the slider mass, solves that 3 × 3 system, and recovers the interior
//! by one back-substitution. The result is the assembled solve's (the same
//! linear system, eliminated in another order): equal to round-off, at a
//! cost linear in the DOFs with no per-step factorisation of the band.
//!
//! A link of up to `PRODUCTS_MAX` interior DOFs (a rod of up to 16
//! elements) goes one step further. Its condensed residual and interior
//! solve are linear in the rotated node vectors and the rigid field's four
//! scalars, with constant coefficients: they are formed once, column by
//! column, by the same core solve, and a step is one product with them
//! (`Products`), in place of the element loop and the core's inverse.
//! Measured (best of 21 interleaved `simulate` runs, 2026-12-18): −18 % on
//! the paper mesh, −29 % with an 8-element rod. It sums in another order:
//! the paper case moves by 1.5e-13 of a column's peak (`tests/reference.rs`).//!
//! The files: this one holds the integrator and its step; `link` one
//! link's condensation (its constant boundary matrix, residual, and the
//! rotations into the border), `products` a small link's step as
//! products with constant columns.

use super::link::LinkPart;
use crate::fem::mesh::{Link, LinkField, Mesh};
use crate::fem::system::{LinearSystem, Rayleigh};
use crate::solver::dense::ldlt_solve;
use crate::solver::newmark::{Newmark, StepFailure};

/// The global joint DOFs the links meet at: u_A, w_A, u_B.
pub(super) const BORDER: usize = 3;

/// No border index.
pub(super) const NONE: usize = usize::MAX;

/// The condensed KED integrator: Newmark state (x, v, a) in the global
/// DOFs of [`Mesh`], and the constant link factorisations.
#[derive(Debug, Clone)]
pub struct CondensedKed {
    scheme: Newmark,
    damping: Rayleigh,
    dt: f64,
    links: [LinkPart; 2],
    /// Global DOF of each border index.
    border: [usize; BORDER],
    /// Border index of each global DOF (usize::MAX if not a border DOF).
    border_of: Vec<usize>,
    slider_u: usize,
    slider_mass: f64,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    xt: Vec<f64>,
    vt: Vec<f64>,
    an: Vec<f64>,
    /// Generalized-α's algorithmic acceleration (unused where plain).
    alg: Vec<f64>,
    dense: [[f64; BORDER]; BORDER],
    rhs: [f64; BORDER],
}

impl CondensedKed {
    /// The integrator for `mesh` with time step `dt`, at rest.
    ///
    /// # Errors
    /// If a link's effective matrix is not positive definite.
    pub fn new(
        mesh: &Mesh,
        dt: f64,
        scheme: Newmark,
        damping: Rayleigh,
    ) -> Result<Self, crate::fem::band::NotPositiveDefinite> {
        // ẍₙ₊₁'s gains in xₙ₊₁, vₙ₊₁: βΔt², γΔt (generalized-α: β′Δt², γ′Δt).
        let (bx, gv) = scheme.gains(dt);
        let cm = 1.0 + gv * damping.alpha;
        let ck = gv * damping.beta + bx;
        let n = mesh.n_dof();
        let nodes = mesh.nodes();
        let (a, b) = (nodes[mesh.rod_start() - 1].dofs, nodes[mesh.rod_end()].dofs);
        // The pin: the rod's A has the crank's A translations.
        debug_assert_eq!(nodes[mesh.rod_start()].dofs[..2], a[..2]);
        let border = [a[0], a[1], b[0]];
        let mut border_of = vec![NONE; n];
        for (i, &g) in border.iter().enumerate() {
            border_of[g] = i;
        }
        let links = [
            LinkPart::new(mesh, Link::Crank, cm, ck, damping.alpha, &border_of)?,
            LinkPart::new(mesh, Link::Rod, cm, ck, damping.alpha, &border_of)?,
        ];
        Ok(CondensedKed {
            scheme,
            damping,
            dt,
            links,
            border,
            border_of,
            slider_u: mesh.slider_u(),
            slider_mass: mesh.spec().slider_mass,
            x: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
            xt: vec![0.0; n],
            vt: vec![0.0; n],
            an: vec![0.0; n],
            alg: vec![0.0; n],
            dense: [[0.0; BORDER]; BORDER],
            rhs: [0.0; BORDER],
        })
    }

    /// Displacements.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Velocities.
    pub fn v(&self) -> &[f64] {
        &self.v
    }

    /// Sets x = v = 0 and the consistent initial acceleration M a = f of
    /// the assembled system `sys` (allocates: a reset, not a step).
    ///
    /// # Errors
    /// If M is not positive definite.
    pub fn start(
        &mut self,
        mesh: &Mesh,
        sys: &impl LinearSystem,
    ) -> Result<(), crate::fem::band::NotPositiveDefinite> {
        self.x.fill(0.0);
        self.v.fill(0.0);
        self.accelerate(mesh, sys)
    }

    /// Sets x and v (global DOFs, [`Mesh`] order) and the consistent
    /// acceleration M a = f − C v − K x of `sys` there (allocates: a
    /// start, not a step).
    ///
    /// # Errors
    /// If M is not positive definite.
    ///
    /// # Panics
    /// If `x` or `v` is not one value per DOF.
    pub fn start_at(
        &mut self,
        mesh: &Mesh,
        sys: &impl LinearSystem,
        x: &[f64],
        v: &[f64],
    ) -> Result<(), crate::fem::band::NotPositiveDefinite> {
        self.x.copy_from_slice(x);
        self.v.copy_from_slice(v);
        self.accelerate(mesh, sys)
    }

    fn accelerate(
        &mut self,
        mesh: &Mesh,
        sys: &impl LinearSystem,
    ) -> Result<(), crate::fem::band::NotPositiveDefinite> {
        let mut m = mesh.new_band();
        sys.residual(&self.x, &self.v, self.damping, &mut self.a);
        sys.effective_matrix(1.0, 0.0, &mut m);
        m.factorize()?;
        m.solve_in_place(&mut self.a);
        self.alg.copy_from_slice(&self.a);
        Ok(())
    }

    /// One step with the link frames and rigid fields at the new time, the
    /// slider's rigid acceleration and the force on it. Commits on success.
    ///
    /// # Errors
    /// [`StepFailure`] if the joint system is not positive definite or the
    /// new state is not finite; the old state is then kept.
    pub fn step(
        &mut self,
        crank: &LinkField,
        rod: &LinkField,
        slider_acc: f64,
        slider_force: f64,
    ) -> Result<(), StepFailure> {
        let sc = self.scheme;
        let dt = self.dt;
        let n = self.x.len();
        {
            // Every slice n long: no bounds checks in the loop.
            let (x, v, a, alg) = (&self.x[..n], &self.v[..n], &self.a[..n], &self.alg[..n]);
            let (xt, vt) = (&mut self.xt[..n], &mut self.vt[..n]);
            let p = sc.predictor(dt);
            for i in 0..n {
                (xt[i], vt[i]) = p.at(x[i], v[i], a[i], alg[i]);
            }
        }
        let (bx, gv) = sc.gains(dt);
        for row in self.dense.iter_mut() {
            row.fill(0.0);
        }
        self.rhs.fill(0.0);
        for (part, f) in self.links.iter_mut().zip([crank, rod]) {
            part.condense(&self.xt, &self.vt, self.damping, f);
            part.add_border(f.cos, f.sin, &mut self.dense, &mut self.rhs);
        }
        let cm = 1.0 + gv * self.damping.alpha;
        let u = self.border_of[self.slider_u];
        self.dense[u][u] += cm * self.slider_mass;
        self.rhs[u] -=
            self.slider_mass * (slider_acc + self.damping.alpha * self.vt[self.slider_u]);
        self.rhs[u] += slider_force;
        ldlt_solve(&mut self.dense, &mut self.rhs).map_err(StepFailure::NotPositiveDefinite)?;
        // Accelerations: the border, then each link's interior.
        for (i, &g) in self.border.iter().enumerate() {
            self.an[g] = self.rhs[i];
        }
        for (part, f) in self.links.iter_mut().zip([crank, rod]) {
            part.boundary_from(f.cos, f.sin, &self.rhs);
            part.cond.back_substitute(&mut part.ri, &part.ab);
            let (c, sn) = (f.cos, f.sin);
            for &[p, v, gu, gw] in &part.trans {
                let (ap, av) = (part.ri[p], part.ri[v]);
                self.an[gu] = c * ap - sn * av;
                self.an[gw] = sn * ap + c * av;
            }
            for &[t, g] in &part.rots {
                self.an[g] = part.ri[t];
            }
        }
        let mut finite = true;
        {
            let an = &self.an[..n];
            let (xt, vt) = (&mut self.xt[..n], &mut self.vt[..n]);
            for i in 0..n {
                xt[i] += bx * an[i];
                vt[i] += gv * an[i];
                finite &= xt[i].is_finite() & vt[i].is_finite() & an[i].is_finite();
            }
        }
        if !finite {
            let index = (0..self.x.len())
                .find(|&i| {
                    !(self.xt[i].is_finite() && self.vt[i].is_finite() && self.an[i].is_finite())
                })
                .unwrap_or(0);
            return Err(StepFailure::NonFinite { index });
        }
        sc.advance_algorithmic(&mut self.alg, &self.a, &self.an);
        std::mem::swap(&mut self.x, &mut self.xt);
        std::mem::swap(&mut self.v, &mut self.vt);
        std::mem::swap(&mut self.a, &mut self.an);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::mesh::LinkField;
    use crate::model::config::ModelConfig;
    use crate::model::ked::KedModel;

    /// The products against the residual and core solve they replace, on
    /// the same links and inputs: 200 steps from rest under moving frames
    /// and rigid fields, with and without mass damping, with an interior
    /// crank node and a rod of 8 or 16 elements (the largest that steps by
    /// products). The two compute the same linear
    /// map in another order, so they agree to round-off: within 1e-11 of
    /// the largest displacement and velocity. Measured: x 3e-14 to 5e-14,
    /// v 1.5e-13 and 3e-13 at 8 elements, 2e-12 at 16 (the stiff axial
    /// modes' accelerations are small differences of large terms, see
    /// below, and the two orders round them differently). A 1e-6 error in
    /// one input (ω²) shows as 1.3e-10 in x.
    /// The accelerations are not compared: those of the stiff axial modes
    /// are small differences of large terms (the elastic force against the
    /// inertial load), and the two orders agree on them to ~1e-10 of their
    /// peak only; they reach x and v through βΔt² and γΔt.
    #[test]
    fn products_equal_the_residual_and_core_solve() {
        for (alpha, n_rod) in [(0.0, 8), (20.0, 8), (0.0, 16)] {
            let cfg = ModelConfig::paper_max_stiffness()
                .edited(|r| {
                    r.mesh.n_crank = 2;
                    r.mesh.n_rod = n_rod;
                    r.slider.offset = 0.03;
                    r.damping.alpha = alpha;
                })
                .unwrap();
            let model = KedModel::new(&cfg);
            let mut fast = CondensedKed::new(
                model.mesh(),
                cfg.dt,
                Newmark::AVERAGE_ACCELERATION,
                model.damping(),
            )
            .unwrap();
            assert!(fast.links.iter().all(|l| l.products.is_some()));
            let mut slow = fast.clone();
            for l in &mut slow.links {
                l.products = None;
            }
            for step in 0..200 {
                let t = step as f64 * cfg.dt;
                // A crank turning at 300 rad/s and speeding up, its rod
                // swinging: frames, accelerations and speeds all change.
                let (phi, psi) = (0.3 + 300.0 * t, 0.2 * (40.0 * t).sin());
                let crank = LinkField {
                    cos: phi.cos(),
                    sin: phi.sin(),
                    a0_axial: 0.0,
                    a0_transverse: 0.0,
                    ang_vel: 300.0 + 5e3 * t,
                    ang_acc: 5e3,
                };
                let rod = LinkField {
                    cos: psi.cos(),
                    sin: psi.sin(),
                    a0_axial: -9e3 * phi.cos(),
                    a0_transverse: 9e3 * phi.sin(),
                    ang_vel: 8.0 * (40.0 * t).cos(),
                    ang_acc: -320.0 * (40.0 * t).sin(),
                };
                for ked in [&mut fast, &mut slow] {
                    ked.step(&crank, &rod, -8e3 * phi.cos(), 0.5).unwrap();
                }
            }
            for (name, a, b) in [("x", fast.x(), slow.x()), ("v", fast.v(), slow.v())] {
                let peak = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let diff = a
                    .iter()
                    .zip(b)
                    .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
                assert!(peak > 0.0, "alpha {alpha}, n_rod {n_rod}: {name} moved");
                assert!(
                    diff <= 1e-11 * peak,
                    "alpha {alpha}, n_rod {n_rod}: {name} differs by {:.2e} of its peak",
                    diff / peak
                );
            }
        }
    }
}
