//! A link as a floating-frame body: its inertia invariants, which do not
//! change, and its inertial and elastic forces at a state.
//!
//! A point at arc length x of the link, with the elastic displacement
//! u(x) = N(x) q in the link's frame (N: eq. 5; q: the link's elastic
//! coordinates), is at r = R + A(θ)(x̄ + u), x̄ = (x, 0), for the frame's
//! origin R and angle θ. Newton's law for every point, projected on the
//! virtual motions δR, δθ, δq, gives (a = Aᵀ R̈, the origin's acceleration
//! in the frame; Ĩ the 90° turn; μ the mass per length, with the slider's
//! point mass at the rod's end):
//!
//! ```text
//! F_R = m a + θ̈ Ĩ S(q) + S̄ q̈ − θ̇² S(q) + 2θ̇ Ĩ S̄ q̇
//! F_θ = S(q)·Ĩᵀa + J(q) θ̈ + s(q)·q̈ + 2θ̇ ρ(q)·q̇
//! F_q = S̄ᵀ a + s(q) θ̈ + M q̈ − θ̇² ρ(q) + 2θ̇ S̃ q̇ + K q + C q̇ + ∇U_G(q)
//! ```
//!
//! with the invariants m = ∫μ, S₀ = ∫μ x̄, S̄ = ∫μ N, J₀ = ∫μ x², j = ∫μ x N_a,
//! s̄ = ∫μ x N_t, M = ∫μ NᵀN (the consistent mass of eq. 5), S̃ = ∫μ Nᵀ Ĩ N
//! (skew), and S(q) = S₀ + S̄ q, J(q) = J₀ + 2 j·q + qᵀMq, s(q) = s̄ + S̃ q,
//! ρ(q) = j + M q. Nothing is linearised in the kinetic energy: these are
//! exact for the shape functions. Elastic forces: K q, Rayleigh damping
//! C = αM + βK on the elastic coordinates only, and the geometric stiffness
//! of each element's membrane strain ε = (p₂ − p₁ + ½ vᵀGv)/h (G = ∫ N_t′ᵀ
//! N_t′, v the element's bending DOFs), from the strain energy ½EAhε²
//! beyond its linear part, U_G = Σ (EA/h)((p₂ − p₁)·½vᵀGv + ⅛(vᵀGv)²): the
//! stiffening of a rotating or axially loaded beam, with the axial force
//! P = EA ε that the bending feels carrying the deflection's own stretch.
//!
//! Element matrices are computed once, by Gauss quadrature of eq. 5 (exact
//! for these polynomials); the forces are formed element by element.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::fem::beam::{
    local_mass, local_stiffness, mul_decoupled, shape, BeamProps, Mat6, Vec6, GAUSS_5,
};

/// Which coupling terms the equations keep: all, for the model; switching
/// one off shows what it does (studies and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Terms {
    /// Coriolis terms 2θ̇ (S̃q̇, ĨS̄q̇, ρ·q̇).
    pub coriolis: bool,
    /// The centrifugal load of the deflection itself, −θ̇² (M q, S̄ q).
    pub softening: bool,
    /// The geometric stiffness of the axial force.
    pub geometric: bool,
}

impl Default for Terms {
    fn default() -> Self {
        Terms {
            coriolis: true,
            softening: true,
            geometric: true,
        }
    }
}

/// No elastic coordinate (a DOF the frame holds).
pub const HELD: usize = usize::MAX;

/// Element DOFs 1, 2, 4, 5: the bending ones.
const BEND: [usize; 4] = [1, 2, 4, 5];

/// The link's frame conventions: which local DOFs (3·node + component)
/// are held by the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// Clamped at node 0 (the crank at the shaft O): p = v = θ = 0 there.
    Clamped,
    /// The chord frame: origin at node 0, x axis through the last node
    /// (the rod A–B): p = v = 0 at node 0, v = 0 at the last node.
    Chord,
}

impl Frame {
    /// Whether local DOF `component` of `node` (of `last` + 1 nodes) is held.
    pub fn holds(self, node: usize, component: usize, last: usize) -> bool {
        match self {
            Frame::Clamped => node == 0,
            Frame::Chord => (node == 0 && component < 2) || (node == last && component == 1),
        }
    }
}

/// A link's invariants and element data.
#[derive(Debug, Clone)]
pub struct Body {
    /// Elements.
    pub elements: usize,
    /// Element length, m.
    pub h: f64,
    /// Number of elastic coordinates.
    pub n: usize,
    /// The coordinate of each local DOF (3·node + component), or [`HELD`].
    pub coord: Vec<usize>,
    /// The local DOF of each coordinate.
    pub slot: Vec<usize>,
    /// Each coordinate's place in the split layout of [`Forces`]' scratch
    /// vectors: the nodes' axial DOFs first, then their (v, θ) pairs, so
    /// that an element's four bending DOFs are contiguous.
    split: Vec<usize>,
    /// The element matrices' blocks in that layout.
    blocks: Blocks,
    /// Element mass and stiffness (eq. 5), link frame.
    pub m_e: Mat6,
    /// Element stiffness.
    pub k_e: Mat6,
    /// Element S̃_e = ∫μ (N_tᵀN_a − N_aᵀN_t).
    pub st_e: Mat6,
    /// EA / h.
    pub ea_h: f64,
    /// G_e over the bending DOFs (v₁, θ₁, v₂, θ₂).
    pub g_e: [[f64; 4]; 4],
    /// A point mass at the last node (the slider), kg, and its coordinate
    /// (the axial p of that node).
    pub tip_mass: f64,
    /// The coordinate of the last node's axial DOF.
    pub tip_p: usize,
    /// Total mass m, kg.
    pub mass: f64,
    /// S₀ₓ = ∫μ x (S₀ = (S₀ₓ, 0)), kg·m.
    pub s0: f64,
    /// J₀ = ∫μ x², kg·m².
    pub j0: f64,
    /// S̄ axial row ∫μ N_a, per coordinate.
    pub sbar_a: Vec<f64>,
    /// S̄ transverse row ∫μ N_t.
    pub sbar_t: Vec<f64>,
    /// j = ∫μ x N_a.
    pub j: Vec<f64>,
    /// s̄ = ∫μ x N_t.
    pub s: Vec<f64>,
}

/// The element matrices' blocks over the axial DOFs (0, 3) and the bending
/// DOFs (1, 2, 4, 5), the bending ones by columns: entry r of a column is
/// bending row r, so that a product is a sum of whole columns, 4 lanes
/// wide, in the order the rows' sums would take (the same numbers).
#[derive(Debug, Clone, Default)]
struct Blocks {
    /// M's and K's bending blocks, column j at `[j]`.
    m: [[f64; 4]; 4],
    k: [[f64; 4]; 4],
    /// G_e, by columns.
    g: [[f64; 4]; 4],
    /// S̃'s axial rows 0 and 3 over the bending columns.
    st_ab: [[f64; 4]; 2],
    /// S̃'s axial columns 0 and 3 over the bending rows.
    st_ba: [[f64; 4]; 2],
}

impl Blocks {
    fn new(m: &Mat6, k: &Mat6, st: &Mat6, g: &[[f64; 4]; 4]) -> Self {
        let cols = |a: &Mat6| std::array::from_fn(|j| BEND.map(|i| a[i][BEND[j]]));
        Blocks {
            m: cols(m),
            k: cols(k),
            g: std::array::from_fn(|j| std::array::from_fn(|r| g[r][j])),
            st_ab: [0, 3].map(|i| BEND.map(|j| st[i][j])),
            st_ba: [0, 3].map(|j| BEND.map(|i| st[i][j])),
        }
    }
}

/// Σⱼ cⱼ xⱼ over the four columns, in the order j = 0..3 in every lane.
#[inline(always)]
fn cols4(c: &[[f64; 4]; 4], x: &[f64; 4]) -> [f64; 4] {
    std::array::from_fn(|r| c[0][r] * x[0] + c[1][r] * x[1] + c[2][r] * x[2] + c[3][r] * x[3])
}

/// x · y in the order 0..3.
#[inline(always)]
fn dot4(x: &[f64; 4], y: &[f64; 4]) -> f64 {
    x[0] * y[0] + x[1] * y[1] + x[2] * y[2] + x[3] * y[3]
}

/// A body's generalized forces (inertial plus elastic) at a state.
#[derive(Debug, Clone)]
pub struct Forces {
    /// F_R in the body frame, N.
    pub f_r: [f64; 2],
    /// F_θ, N·m.
    pub f_theta: f64,
    /// F_q, one per coordinate.
    pub f_q: Vec<f64>,
    /// S(q) = S₀ + S̄q, kg·m (for Newton's matrix).
    pub s: [f64; 2],
    /// J(q), kg·m².
    pub j: f64,
    /// Scratch: q, q̇, q̈ and F over every local DOF (held ones zero).
    full: [Vec<f64>; 4],
}

impl Forces {
    /// Room for a body's forces.
    pub fn new(body: &Body) -> Self {
        let nl = 3 * (body.elements + 1);
        Forces {
            f_r: [0.0; 2],
            f_theta: 0.0,
            f_q: vec![0.0; body.n],
            s: [0.0; 2],
            j: 0.0,
            full: std::array::from_fn(|_| vec![0.0; nl]),
        }
    }
}

/// The motion of a body's frame: angular velocity and acceleration, and
/// the origin's acceleration in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMotion {
    /// θ̇, rad/s.
    pub w: f64,
    /// θ̈, rad/s².
    pub dw: f64,
    /// a = Aᵀ R̈, m/s².
    pub a: [f64; 2],
}

impl Body {
    /// The link's elastic mass (with the tip mass) and stiffness over its
    /// coordinates, dense: for start-up work (allocates).
    pub fn dense_matrices(&self) -> (nalgebra::DMatrix<f64>, nalgebra::DMatrix<f64>) {
        let n = self.n;
        let (mut m, mut k) = (
            nalgebra::DMatrix::zeros(n, n),
            nalgebra::DMatrix::zeros(n, n),
        );
        for e in 0..self.elements {
            for i in 0..6 {
                for j in 0..6 {
                    let (ci, cj) = (self.coord[3 * e + i], self.coord[3 * e + j]);
                    if ci != HELD && cj != HELD {
                        m[(ci, cj)] += self.m_e[i][j];
                        k[(ci, cj)] += self.k_e[i][j];
                    }
                }
            }
        }
        if self.tip_p != HELD {
            m[(self.tip_p, self.tip_p)] += self.tip_mass;
        }
        (m, k)
    }

    /// The invariants of a uniform link of `length`, `props`, `elements`
    /// elements in the given frame, with `tip_mass` at its last node.
    pub fn new(
        length: f64,
        props: &BeamProps,
        elements: usize,
        frame: Frame,
        tip_mass: f64,
    ) -> Self {
        let h = length / elements as f64;
        let mu = props.line_mass();
        let mut coord = Vec::with_capacity(3 * (elements + 1));
        let mut n = 0;
        for node in 0..=elements {
            for c in 0..3 {
                if frame.holds(node, c, elements) {
                    coord.push(HELD);
                } else {
                    coord.push(n);
                    n += 1;
                }
            }
        }
        let mut st_e = [[0.0; 6]; 6];
        for &(xi, w) in &GAUSS_5 {
            let (na, nt) = shape(xi, h);
            for i in 0..6 {
                for j in 0..6 {
                    st_e[i][j] += w * h * mu * (nt[i] * na[j] - na[i] * nt[j]);
                }
            }
        }
        let g = [
            [36.0, 3.0 * h, -36.0, 3.0 * h],
            [3.0 * h, 4.0 * h * h, -3.0 * h, -h * h],
            [-36.0, -3.0 * h, 36.0, -3.0 * h],
            [3.0 * h, -h * h, -3.0 * h, 4.0 * h * h],
        ];
        let g_e = g.map(|r| r.map(|v| v / (30.0 * h)));
        let (mut sbar_a, mut sbar_t, mut jv, mut sv) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut s0, mut j0) = (0.0, 0.0);
        for e in 0..elements {
            let xe = h * e as f64;
            for &(xi, w) in &GAUSS_5 {
                let x = xe + h * xi;
                let dm = w * h * mu;
                s0 += dm * x;
                j0 += dm * x * x;
                let (na, nt) = shape(xi, h);
                for i in 0..6 {
                    let c = coord[3 * e + i];
                    if c == HELD {
                        continue;
                    }
                    sbar_a[c] += dm * na[i];
                    sbar_t[c] += dm * nt[i];
                    jv[c] += dm * x * na[i];
                    sv[c] += dm * x * nt[i];
                }
            }
        }
        let tip_p = coord[3 * elements];
        let slot: Vec<usize> = (0..coord.len()).filter(|&d| coord[d] != HELD).collect();
        let nodes = elements + 1;
        let split = slot
            .iter()
            .map(|&d| match (d / 3, d % 3) {
                (node, 0) => node,
                (node, c) => nodes + 2 * node + c - 1,
            })
            .collect();
        let (m_e, k_e) = (local_mass(props, h), local_stiffness(props, h));
        let mut mass = mu * length;
        if tip_mass > 0.0 {
            mass += tip_mass;
            s0 += tip_mass * length;
            j0 += tip_mass * length * length;
            if tip_p != HELD {
                sbar_a[tip_p] += tip_mass;
                jv[tip_p] += tip_mass * length;
            }
        }
        Body {
            elements,
            h,
            n,
            coord,
            slot,
            split,
            blocks: Blocks::new(&m_e, &k_e, &st_e, &g_e),
            m_e,
            k_e,
            st_e,
            ea_h: props.youngs_modulus * props.area / h,
            g_e,
            tip_mass,
            tip_p,
            mass,
            s0,
            j0,
            sbar_a,
            sbar_t,
            j: jv,
            s: sv,
        }
    }

    /// An element's coordinates' values (0 where held).
    #[inline]
    fn gather(&self, e: usize, q: &[f64]) -> Vec6 {
        let mut out = [0.0; 6];
        for (o, &c) in out.iter_mut().zip(&self.coord[3 * e..3 * e + 6]) {
            if c != HELD {
                *o = q[c];
            }
        }
        out
    }

    /// q̇ᵀ (αM + βK) q̇, W.
    pub fn damping_power(&self, qd: &[f64], alpha: f64, beta: f64) -> f64 {
        let mut p = 0.0;
        for e in 0..self.elements {
            let v = self.gather(e, qd);
            p += alpha * dot6(&v, &mul_decoupled(&self.m_e, &v))
                + beta * dot6(&v, &mul_decoupled(&self.k_e, &v));
        }
        if self.tip_p != HELD {
            p += alpha * self.tip_mass * qd[self.tip_p] * qd[self.tip_p];
        }
        p
    }

    /// Strain energy ½ qᵀKq + U_G, J.
    pub fn strain_energy(&self, q: &[f64]) -> f64 {
        let mut u = 0.0;
        for e in 0..self.elements {
            let qe = self.gather(e, q);
            let kq = mul_decoupled(&self.k_e, &qe);
            u += 0.5 * dot6(&qe, &kq);
            let v = BEND.map(|i| qe[i]);
            let stretch = 0.5 * quad4(&self.g_e, &v);
            u += self.ea_h * ((qe[3] - qe[0]) * stretch + 0.5 * stretch * stretch);
        }
        u
    }

    /// The generalized forces at (q, q̇, q̈) under the frame motion `fm`,
    /// with Rayleigh damping (α, β) on the elastic coordinates, keeping
    /// `terms`; `out` from [`Forces::new`] of this body.
    #[allow(clippy::too_many_arguments)]
    pub fn forces(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        fm: &FrameMotion,
        (alpha, beta): (f64, f64),
        terms: Terms,
        out: &mut Forces,
    ) {
        let (w, dw, a) = (fm.w, fm.dw, fm.a);
        let w2 = w * w;
        // The switched-off terms get a zero factor.
        let wc = if terms.coriolis { w } else { 0.0 };
        let w2s = if terms.softening { w2 } else { 0.0 };
        let [fq_full, qf, qdf, qddf] = &mut out.full;
        for (c, &d) in self.split.iter().enumerate() {
            qf[d] = q[c];
            qdf[d] = qd[c];
            qddf[d] = qdd[c];
        }
        fq_full.fill(0.0);
        // The split layout: axial DOFs of the nodes, then their (v, θ).
        let nodes = self.elements + 1;
        let (qa, qb) = qf.split_at(nodes);
        let (qda, qdb) = qdf.split_at(nodes);
        let (qdda, qddb) = qddf.split_at(nodes);
        let (fa, fb) = fq_full.split_at_mut(nodes);
        let bl = &self.blocks;
        let (m, k) = (&self.m_e, &self.k_e);
        let (ma, mb) = (m[0][0], m[0][3]);
        let (ka, kb) = (k[0][0], k[0][3]);
        let four = |v: &[f64], e: usize| -> [f64; 4] { v[2 * e..2 * e + 4].try_into().expect("4") };
        let (mut q_mq, mut qd_mq, mut qdd_stq) = (0.0, 0.0, 0.0);
        for e in 0..self.elements {
            // Axial (p₁, p₂) and bending (v₁, θ₁, v₂, θ₂) parts of the
            // element's DOFs 0..6: (0, 3) and (1, 2, 4, 5).
            let (xa, xda, xdda) = (
                [qa[e], qa[e + 1]],
                [qda[e], qda[e + 1]],
                [qdda[e], qdda[e + 1]],
            );
            let (xb, xdb, xddb) = (four(qb, e), four(qdb, e), four(qddb, e));
            let acc_a: [f64; 2] = std::array::from_fn(|i| xdda[i] + alpha * xda[i]);
            let acc_b: [f64; 4] = std::array::from_fn(|i| xddb[i] + alpha * xdb[i]);
            let stiff_a: [f64; 2] = std::array::from_fn(|i| xa[i] + beta * xda[i]);
            let stiff_b: [f64; 4] = std::array::from_fn(|i| xb[i] + beta * xdb[i]);
            let axial = |a: f64, b: f64, x: &[f64; 2]| [a * x[0] + b * x[1], b * x[0] + a * x[1]];
            let (mq_a, macc_a, kq_a) = (
                axial(ma, mb, &xa),
                axial(ma, mb, &acc_a),
                axial(ka, kb, &stiff_a),
            );
            let (mq_b, macc_b, kq_b) = (
                cols4(&bl.m, &xb),
                cols4(&bl.m, &acc_b),
                cols4(&bl.k, &stiff_b),
            );
            // S̃ couples axial and bending DOFs only (16 products).
            let skew = |ya: &[f64; 2], yb: &[f64; 4]| {
                let a = [dot4(&bl.st_ab[0], yb), dot4(&bl.st_ab[1], yb)];
                let b: [f64; 4] =
                    std::array::from_fn(|r| bl.st_ba[0][r] * ya[0] + bl.st_ba[1][r] * ya[1]);
                (a, b)
            };
            let (stq_a, stq_b) = skew(&xa, &xb);
            // S̃ (θ̈ q + 2θ̇ q̇) in one product.
            let mix_a: [f64; 2] = std::array::from_fn(|i| dw * xa[i] + 2.0 * wc * xda[i]);
            let mix_b: [f64; 4] = std::array::from_fn(|i| dw * xb[i] + 2.0 * wc * xdb[i]);
            let (stmix_a, stmix_b) = skew(&mix_a, &mix_b);
            // The quadratic forms in the element's DOF order 0..6.
            let order = |a: &[f64; 2], b: &[f64; 4]| [a[0], b[0], b[1], a[1], b[2], b[3]];
            let (qe, qde, qdde) = (order(&xa, &xb), order(&xda, &xdb), order(&xdda, &xddb));
            let (mq, stq) = (order(&mq_a, &mq_b), order(&stq_a, &stq_b));
            for i in 0..6 {
                q_mq += qe[i] * mq[i];
                qd_mq += qde[i] * mq[i];
                qdd_stq += qdde[i] * stq[i];
            }
            let fe_b = &mut fb[2 * e..2 * e + 4];
            for i in 0..2 {
                fa[e + i] += macc_a[i] - w2s * mq_a[i] + kq_a[i] + stmix_a[i];
            }
            for r in 0..4 {
                fe_b[r] += macc_b[r] - w2s * mq_b[r] + kq_b[r] + stmix_b[r];
            }
            if terms.geometric {
                // The membrane strain's terms: the axial force
                // P = EA (p₂ − p₁ + ½ vᵀGv)/h on the bending DOFs, and its
                // stretch ½ EA vᵀGv/h on the axial ones.
                let gv = cols4(&bl.g, &xb);
                let half = 0.5 * self.ea_h * dot4(&xb, &gv);
                let p = self.ea_h * (xa[1] - xa[0]) + half;
                for r in 0..4 {
                    fe_b[r] += p * gv[r];
                }
                fa[e] -= half;
                fa[e + 1] += half;
            }
        }
        let fq = &mut out.f_q;
        // Link-level terms: S̄ᵀa + s̄ θ̈ − θ̇² j, and the elements'.
        for (c, &d) in self.split.iter().enumerate() {
            fq[c] = self.sbar_a[c] * a[0] + self.sbar_t[c] * a[1] + self.s[c] * dw - w2 * self.j[c]
                + fq_full[d];
        }
        // The point mass at the tip: on its axial coordinate only (its
        // transverse displacement is the frame's, or a coordinate with no
        // mass of its own).
        if self.tip_mass > 0.0 && self.tip_p != HELD {
            let c = self.tip_p;
            let m = self.tip_mass;
            fq[c] += m * (qdd[c] + alpha * qd[c] - w2s * q[c]);
            q_mq += m * q[c] * q[c];
            qd_mq += m * qd[c] * q[c];
        }
        // S(q) = S₀ + S̄q, J(q), s(q)·q̈ = s̄·q̈ + (S̃q)·q̈, ρ(q)·q̇ = j·q̇ + qᵀMq̇.
        let (mut sa_q, mut st_q, mut j_q, mut s_qdd, mut j_qd) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut sa_qdd, mut st_qdd, mut sa_qd, mut st_qd) = (0.0, 0.0, 0.0, 0.0);
        for c in 0..self.n {
            let (sa, stt) = (self.sbar_a[c], self.sbar_t[c]);
            sa_q += sa * q[c];
            st_q += stt * q[c];
            j_q += self.j[c] * q[c];
            j_qd += self.j[c] * qd[c];
            s_qdd += self.s[c] * qdd[c];
            sa_qdd += sa * qdd[c];
            st_qdd += stt * qdd[c];
            sa_qd += sa * qd[c];
            st_qd += stt * qd[c];
        }
        let sx = self.s0 + sa_q;
        let sy = st_q;
        let jq = self.j0 + 2.0 * j_q + q_mq;
        let s_qdd = s_qdd + qdd_stq;
        let rho_qd = j_qd + qd_mq;
        // Softening off: the centrifugal term −θ̇² S(q) keeps only S₀.
        let (sxs, sys) = if terms.softening {
            (sx, sy)
        } else {
            (self.s0, 0.0)
        };
        // F_R = m a + θ̈ Ĩ S − θ̇² S + S̄ q̈ + 2θ̇ Ĩ S̄ q̇ (Ĩ (x, y) = (−y, x)).
        out.f_r = [
            self.mass * a[0] - dw * sy - w2 * sxs + sa_qdd - 2.0 * wc * st_qd,
            self.mass * a[1] + dw * sx - w2 * sys + st_qdd + 2.0 * wc * sa_qd,
        ];
        // F_θ = S·Ĩᵀa + J θ̈ + s·q̈ + 2θ̇ ρ·q̇ (S·Ĩᵀa = Sₓ a_y − S_y aₓ).
        out.f_theta = sx * a[1] - sy * a[0] + jq * dw + s_qdd + 2.0 * wc * rho_qd;
        out.s = [sx, sy];
        out.j = jq;
    }
}

#[inline]
fn dot6(a: &Vec6, b: &Vec6) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[inline]
fn mul4(g: &[[f64; 4]; 4], v: &[f64; 4]) -> [f64; 4] {
    g.map(|r| r[0] * v[0] + r[1] * v[1] + r[2] * v[2] + r[3] * v[3])
}

#[inline]
fn quad4(g: &[[f64; 4]; 4], v: &[f64; 4]) -> f64 {
    let gv = mul4(g, v);
    v[0] * gv[0] + v[1] * gv[1] + v[2] * gv[2] + v[3] * gv[3]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rod() -> BeamProps {
        BeamProps {
            area: 1.225e-4,
            second_moment: 2.726e-9,
            youngs_modulus: 0.71e11,
            density: 2710.0,
        }
    }

    /// The invariants of a uniform bar in closed form: m = μl, S₀ = μl²/2,
    /// J₀ = μl³/3; S̃ skew; M's quadrature equals eq. 5's consistent mass.
    #[test]
    fn invariants_of_a_uniform_bar() {
        let (l, p) = (0.4, rod());
        let mu = p.line_mass();
        for frame in [Frame::Clamped, Frame::Chord] {
            let b = Body::new(l, &p, 4, frame, 0.0);
            assert!((b.mass - mu * l).abs() < 1e-15 * b.mass);
            assert!((b.s0 - mu * l * l / 2.0).abs() < 1e-13 * b.s0);
            assert!((b.j0 - mu * l.powi(3) / 3.0).abs() < 1e-13 * b.j0);
            for i in 0..6 {
                for j in 0..6 {
                    assert!((b.st_e[i][j] + b.st_e[j][i]).abs() < 1e-18);
                }
            }
            // Σ S̄_a over the axial DOFs of all nodes, including held ones,
            // would be the mass; here the held ones are left out.
            let sum: f64 = b.sbar_a.iter().sum();
            assert!(sum <= b.mass * (1.0 + 1e-12));
        }
        let mut mq = [[0.0; 6]; 6];
        let h = 0.1;
        for &(xi, w) in &GAUSS_5 {
            let (na, nt) = shape(xi, h);
            for i in 0..6 {
                for j in 0..6 {
                    mq[i][j] += w * h * p.line_mass() * (na[i] * na[j] + nt[i] * nt[j]);
                }
            }
        }
        let m = local_mass(&p, h);
        for i in 0..6 {
            for j in 0..6 {
                assert!((mq[i][j] - m[i][j]).abs() < 1e-14 * m[0][0], "{i} {j}");
            }
        }
    }

    /// The geometric stiffness G = ∫ N_t′ᵀ N_t′ by quadrature.
    #[test]
    fn geometric_matrix_is_the_slope_integral() {
        let (h, d) = (0.1, 1e-6);
        let b = Body::new(0.4, &rod(), 4, Frame::Chord, 0.0);
        for (a, &i) in BEND.iter().enumerate() {
            for (c, &j) in BEND.iter().enumerate() {
                let mut g = 0.0;
                for &(xi, w) in &GAUSS_5 {
                    let slope =
                        |k: usize| (shape(xi + d, h).1[k] - shape(xi - d, h).1[k]) / (2.0 * d * h);
                    g += w * h * slope(i) * slope(j);
                }
                assert!((g - b.g_e[a][c]).abs() < 1e-7 * b.g_e[0][0], "{a} {c}");
            }
        }
    }

    /// The elastic forces at rest are the strain energy's gradient, the
    /// membrane term ⅛ EA (∫v′²)²/h included (central differences of
    /// `strain_energy` at a deflection of a few millimetres, where that
    /// term is a fifth of the geometric one; the bound is the differences'
    /// rounding, 10⁻⁷ of the largest force). And a chord-frame rod bent
    /// to a half sine v = a sin(πs/l), its axial DOFs at 0, pulls on its
    /// free end with the last element's membrane force ½(EA/h)∫v′² ds,
    /// the integral of a²k²cos²(ks) over [l − h, l] in closed form.
    #[test]
    fn elastic_forces_are_the_strain_energys_gradient() {
        let l = 0.4;
        let b = Body::new(l, &rod(), 8, Frame::Chord, 0.0);
        let n = b.n;
        let none = FrameMotion {
            w: 0.0,
            dw: 0.0,
            a: [0.0, 0.0],
        };
        let force = |q: &[f64]| {
            let mut out = Forces::new(&b);
            let zero = vec![0.0; n];
            b.forces(
                q,
                &zero,
                &zero,
                &none,
                (0.0, 0.0),
                Terms::default(),
                &mut out,
            );
            out.f_q.clone()
        };
        // A half sine of 4 mm with a small axial stretch.
        let a = 4e-3;
        let k = std::f64::consts::PI / l;
        let mut q = vec![0.0; n];
        for (c, &local) in b.slot.iter().enumerate() {
            let (node, comp) = (local / 3, local % 3);
            let x = node as f64 * b.h;
            q[c] = match comp {
                0 => 1e-6 * x / l,
                1 => a * (k * x).sin(),
                _ => a * k * (k * x).cos(),
            };
        }
        let f = force(&q);
        let scale = f.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for c in 0..n {
            let d = 1e-9;
            let (mut up, mut down) = (q.clone(), q.clone());
            up[c] += d;
            down[c] -= d;
            let grad = (b.strain_energy(&up) - b.strain_energy(&down)) / (2.0 * d);
            assert!(
                (grad - f[c]).abs() < 1e-7 * scale,
                "{c}: {grad} against {}",
                f[c]
            );
        }
        // No stretch, only the deflection: the tip's axial force is the
        // last element's membrane force ½EA/h ∫v′² over it.
        for (c, &local) in b.slot.iter().enumerate() {
            if local % 3 == 0 {
                q[c] = 0.0;
            }
        }
        let got = force(&q)[b.tip_p];
        let (ea, h) = (rod().youngs_modulus * rod().area, b.h);
        let slope2 = a
            * a
            * k
            * k
            * (h / 2.0 + ((2.0 * k * l).sin() - (2.0 * k * (l - h)).sin()) / (4.0 * k));
        let want = 0.5 * ea / h * slope2;
        eprintln!("membrane force {got} N against {want} N");
        // The Hermite cubic's slope error on the sine: measured 2.7e-6.
        assert!((got - want).abs() < 1e-5 * want, "{got} against {want}");
    }
}
