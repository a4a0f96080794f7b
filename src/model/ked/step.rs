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

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::fem::beam::{mul_decoupled, Mat6};
use crate::fem::link::{Kind, LinkLayout, Role};
use crate::fem::mesh::{Link, LinkField, Mesh, FIXED};
use crate::fem::system::{LinearSystem, Rayleigh};
use crate::solver::condensed::Condensed;
use crate::solver::dense::ldlt_solve;
use crate::solver::newmark::{Newmark, StepFailure};

/// The global joint DOFs the links meet at: u_A, w_A, u_B.
const BORDER: usize = 3;

/// One link, condensed.
#[derive(Debug, Clone)]
struct LinkPart {
    layout: LinkLayout,
    /// Element length, m.
    h: f64,
    m_e: Mat6,
    k_e: Mat6,
    /// Global DOFs (u, w, θ) of each node ([`FIXED`] where held).
    node_dofs: Vec<[usize; 3]>,
    /// The condensed interior; U = S_Ib.
    cond: Condensed,
    /// Ŝ = S_bb − Γ, row-major n_b × n_b.
    s_hat: Vec<f64>,
    /// For each boundary node (2 boundary DOFs p, v in order), the
    /// border indices of its global (u, w) (`NONE` where held).
    bnodes: Vec<[usize; 2]>,
    /// Scratch: the node vectors βṽ + x̃ and αṽ + ẍ₀, and the residual, in
    /// the link frame (3 per node).
    y: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    /// Scratch: interior residual (then accelerations), boundary values.
    ri: Vec<f64>,
    t: Vec<f64>,
    ab: Vec<f64>,
}

/// No border index.
const NONE: usize = usize::MAX;

/// Qᵀ B Q for a 2 × 2 node block B of link-frame translations (p, v),
/// with Q = [c s; −s c] taking global (u, w) to them.
#[inline]
fn rotate_block(b: &[f64], nb: usize, c: f64, s: f64) -> [[f64; 2]; 2] {
    let (b00, b01, b10, b11) = (b[0], b[1], b[nb], b[nb + 1]);
    // T = B Q (columns), then Qᵀ T (rows).
    let t = [
        [c * b00 - s * b01, s * b00 + c * b01],
        [c * b10 - s * b11, s * b10 + c * b11],
    ];
    [
        [c * t[0][0] - s * t[1][0], c * t[0][1] - s * t[1][1]],
        [s * t[0][0] + c * t[1][0], s * t[0][1] + c * t[1][1]],
    ]
}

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
    dense: [[f64; BORDER]; BORDER],
    rhs: [f64; BORDER],
}

fn effective(m: &Mat6, k: &Mat6, cm: f64, ck: f64) -> Mat6 {
    let mut s = [[0.0; 6]; 6];
    for ((sr, mr), kr) in s.iter_mut().zip(m).zip(k) {
        for ((sv, mv), kv) in sr.iter_mut().zip(mr).zip(kr) {
            *sv = cm * mv + ck * kv;
        }
    }
    s
}

impl LinkPart {
    fn new(
        mesh: &Mesh,
        link: Link,
        cm: f64,
        ck: f64,
        border_of: &[usize],
    ) -> Result<Self, crate::fem::band::NotPositiveDefinite> {
        let (m_e, k_e, h) = mesh.element_matrices(link);
        let node_dofs: Vec<[usize; 3]> = mesh
            .nodes()
            .iter()
            .filter(|n| n.link == link)
            .map(|n| n.dofs)
            .collect();
        let last = node_dofs.len() - 1;
        // Joint nodes: the crank's A (its last), the rod's A and B.
        let joint = |node: usize| match link {
            Link::Crank => node == last,
            Link::Rod => node == 0 || node == last,
        };
        let layout = LinkLayout::new(last, |node, c| {
            if node_dofs[node].iter().all(|&d| d == FIXED) {
                Kind::Fixed
            } else if joint(node) && c < 2 {
                // Both translations of a joint are boundary DOFs, even where
                // the global w is held (B): they are rotations of (u, w).
                Kind::Boundary
            } else {
                Kind::Interior
            }
        });
        let (ni, nb) = (layout.interior().len(), layout.boundary().len());
        let part = layout.assemble(&effective(&m_e, &k_e, cm, ck));
        let cond = Condensed::new(part.ii, &part.ib, nb)?;
        let mut s_hat = part.bb;
        for i in 0..nb {
            for j in 0..nb {
                s_hat[i * nb + j] -= cond.gram(i, j);
            }
        }
        // Boundary DOFs come in pairs (p, v) of a node, in node order.
        let bnodes = layout
            .boundary()
            .chunks_exact(2)
            .map(|c| {
                let node = c[0] / 3;
                debug_assert_eq!(c, [3 * node, 3 * node + 1]);
                let g = |k: usize| match node_dofs[node][k] {
                    FIXED => NONE,
                    d => border_of[d],
                };
                [g(0), g(1)]
            })
            .collect();
        let n_local = 3 * (last + 1);
        Ok(LinkPart {
            h,
            m_e,
            k_e,
            node_dofs,
            cond,
            s_hat,
            bnodes,
            y: vec![0.0; n_local],
            z: vec![0.0; n_local],
            r: vec![0.0; n_local],
            ri: vec![0.0; ni],
            t: vec![0.0; nb],
            ab: vec![0.0; nb],
            layout,
        })
    }

    /// The link-frame node vectors βṽ + x̃ and αṽ + ẍ₀ of the rigid field
    /// and the residual −Σ (K_e y_e + M_e z_e), element by element.
    fn residual(&mut self, xt: &[f64], vt: &[f64], damping: Rayleigh, f: &LinkField) {
        let get = |a: &[f64], d: usize| if d == FIXED { 0.0 } else { a[d] };
        let (c, sn) = (f.cos, f.sin);
        let w2 = f.ang_vel * f.ang_vel;
        for (k, dofs) in self.node_dofs.iter().enumerate() {
            let (mut y, mut z) = ([0.0; 3], [0.0; 3]);
            for ((yi, zi), &d) in y.iter_mut().zip(&mut z).zip(dofs) {
                let vd = get(vt, d);
                *yi = damping.beta * vd + get(xt, d);
                *zi = damping.alpha * vd;
            }
            let s = self.h * k as f64;
            let o = 3 * k;
            self.y[o] = c * y[0] + sn * y[1];
            self.y[o + 1] = -sn * y[0] + c * y[1];
            self.y[o + 2] = y[2];
            self.z[o] = (c * z[0] + sn * z[1]) + (f.a0_axial - s * w2);
            self.z[o + 1] = (-sn * z[0] + c * z[1]) + (f.a0_transverse + s * f.ang_acc);
            self.z[o + 2] = z[2] + f.ang_acc;
        }
        self.r.fill(0.0);
        for e in 0..self.layout.elements() {
            let o = 3 * e;
            let mut ye = [0.0; 6];
            let mut ze = [0.0; 6];
            ye.copy_from_slice(&self.y[o..o + 6]);
            ze.copy_from_slice(&self.z[o..o + 6]);
            let ky = mul_decoupled(&self.k_e, &ye);
            let mz = mul_decoupled(&self.m_e, &ze);
            for ((ri, a), b) in self.r[o..o + 6].iter_mut().zip(ky).zip(mz) {
                *ri -= a + b;
            }
        }
    }

    /// Adds this link's condensed boundary matrix and residual, rotated
    /// into the global border DOFs, to `dense` and `rhs`.
    fn add_border(
        &self,
        c: f64,
        sn: f64,
        dense: &mut [[f64; BORDER]; BORDER],
        rhs: &mut [f64; BORDER],
    ) {
        let nb = self.t.len();
        for (i, gi) in self.bnodes.iter().enumerate() {
            // The condensed boundary residual r_b − S_bI S_II⁻¹ r_I, to global.
            let o = 2 * i;
            let d = self.layout.boundary();
            let sv = [self.r[d[o]] - self.t[o], self.r[d[o + 1]] - self.t[o + 1]];
            let g = [c * sv[0] - sn * sv[1], sn * sv[0] + c * sv[1]];
            for (&gi, gv) in gi.iter().zip(g) {
                if gi != NONE {
                    rhs[gi] += gv;
                }
            }
            for (j, gj) in self.bnodes.iter().enumerate() {
                let blk = rotate_block(&self.s_hat[o * nb + 2 * j..], nb, c, sn);
                for (a, &ga) in gi.iter().enumerate() {
                    if ga == NONE {
                        continue;
                    }
                    for (b, &gb) in gj.iter().enumerate() {
                        if gb != NONE {
                            dense[ga][gb] += blk[a][b];
                        }
                    }
                }
            }
        }
    }

    /// The boundary DOFs' accelerations from the border's: (p, v) = Q(u, w).
    fn boundary_from(&mut self, c: f64, sn: f64, border: &[f64; BORDER]) {
        for (i, gi) in self.bnodes.iter().enumerate() {
            let get = |g: usize| if g == NONE { 0.0 } else { border[g] };
            let (u, w) = (get(gi[0]), get(gi[1]));
            self.ab[2 * i] = c * u + sn * w;
            self.ab[2 * i + 1] = -sn * u + c * w;
        }
    }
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
        let cm = 1.0 + scheme.gamma * dt * damping.alpha;
        let ck = scheme.gamma * dt * damping.beta + scheme.beta * dt * dt;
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
            LinkPart::new(mesh, Link::Crank, cm, ck, &border_of)?,
            LinkPart::new(mesh, Link::Rod, cm, ck, &border_of)?,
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
        let mut m = mesh.new_band();
        sys.residual(&self.x, &self.v, self.damping, &mut self.a);
        sys.effective_matrix(1.0, 0.0, &mut m);
        m.factorize()?;
        m.solve_in_place(&mut self.a);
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
        let Newmark { gamma, beta } = self.scheme;
        let dt = self.dt;
        let (cx, cv) = ((0.5 - beta) * dt * dt, (1.0 - gamma) * dt);
        let n = self.x.len();
        {
            // Every slice n long: no bounds checks in the loop.
            let (x, v, a) = (&self.x[..n], &self.v[..n], &self.a[..n]);
            let (xt, vt) = (&mut self.xt[..n], &mut self.vt[..n]);
            for i in 0..n {
                xt[i] = x[i] + dt * v[i] + cx * a[i];
                vt[i] = v[i] + cv * a[i];
            }
        }
        for row in self.dense.iter_mut() {
            row.fill(0.0);
        }
        self.rhs.fill(0.0);
        for (part, f) in self.links.iter_mut().zip([crank, rod]) {
            part.residual(&self.xt, &self.vt, self.damping, f);
            for (p, &d) in part.layout.interior().iter().enumerate() {
                part.ri[p] = part.r[d];
            }
            part.cond.solve_core(&mut part.ri, &mut part.t);
            part.add_border(f.cos, f.sin, &mut self.dense, &mut self.rhs);
        }
        let cm = 1.0 + gamma * dt * self.damping.alpha;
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
            for (node, dofs) in part.node_dofs.iter().enumerate() {
                let o = 3 * node;
                let role = |k: usize| part.layout.role(o + k);
                if let (Role::Interior(p), Role::Interior(v)) = (role(0), role(1)) {
                    let (ap, av) = (part.ri[p], part.ri[v]);
                    self.an[dofs[0]] = c * ap - sn * av;
                    self.an[dofs[1]] = sn * ap + c * av;
                }
                if let Role::Interior(t) = role(2) {
                    self.an[dofs[2]] = part.ri[t];
                }
            }
        }
        let (bx, gv) = (beta * dt * dt, gamma * dt);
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
        std::mem::swap(&mut self.x, &mut self.xt);
        std::mem::swap(&mut self.v, &mut self.vt);
        std::mem::swap(&mut self.a, &mut self.an);
        Ok(())
    }
}
