//! One link of the condensed KED step, in its own frame.
//!
//! A link's effective matrix S = (1 + γΔtα) M + (γΔtβ + β_NΔt²) K is
//! constant in its frame. Split into interior (I) and boundary (b) DOFs,
//! the boundary being the joint nodes' translations (p, v), the interior
//! is factorised once and condensed away:
//!
//!   Ŝ = S_bb − S_bI S_II⁻¹ S_Ib,  r̂_b = r_b − S_bI S_II⁻¹ r_I,
//!
//! with r = −Σₑ (Kₑ yₑ + Mₑ zₑ) the residual of the predicted state: y =
//! βṽ + x̃ and z = αṽ + ẍ₀ in the link frame, ẍ₀ the rigid field's
//! acceleration (eq. 4 rotates a node's global (u, w) into (p, v) by
//! Q = [c s; −s c]). A step rotates Ŝ and r̂_b into the global border
//! DOFs as QᵀŜQ and Qᵀr̂_b, and after the border's solve recovers the
//! boundary's (p, v) = Q(u, w) and the interior by back-substitution.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use super::products::Products;
use super::step::{BORDER, NONE};
use crate::fem::beam::{effective, mul_decoupled, Mat6};
use crate::fem::link::{Kind, LinkLayout, Role};
use crate::fem::mesh::{Link, LinkField, Mesh, FIXED};
use crate::fem::system::Rayleigh;
use crate::solver::condensed::{Condensed, DENSE_MAX};

/// The largest interior (in DOFs) whose link steps by [`Products`]; a
/// larger one steps by its element loop and core solve. Set by accuracy,
/// not speed. A product sums terms that cancel (see [`Products`]), and
/// its round-off grows with the link: against the assembled band solve of
/// flexcrank 5cd3e71 (the paper's preset, undamped, 1 s), products leave
/// 4e-13 of a column's peak at 4 rod elements, 2.1e-12 at 8 and at 16
/// (the element loop: 2e-13, 8e-13, 1.9e-12), but 1.9e-10 at 32 over
/// 0.5 s (the element loop: 6e-12). (Products would still be faster there:
/// −40 % at 32 elements, −8 % at 64.)
const PRODUCTS_MAX: usize = DENSE_MAX;

/// One link, condensed.
#[derive(Debug, Clone)]
pub(super) struct LinkPart {
    layout: LinkLayout,
    /// Element length, m.
    h: f64,
    m_e: Mat6,
    k_e: Mat6,
    /// Global DOFs (u, w, θ) of each node ([`FIXED`] where held).
    node_dofs: Vec<[usize; 3]>,
    /// The condensed interior; U = S_Ib.
    pub(super) cond: Condensed,
    /// Ŝ = S_bb − Γ in 2 × 2 blocks of boundary nodes (i, j), at i·n + j
    /// for n boundary nodes.
    s_hat: Vec<[[f64; 2]; 2]>,
    /// For each boundary node (2 boundary DOFs p, v in order), the
    /// border indices of its global (u, w) (`NONE` where held).
    bnodes: Vec<[usize; 2]>,
    /// Scratch: the node vectors βṽ + x̃ and αṽ + ẍ₀, and the residual, in
    /// the link frame (3 per node).
    y: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
    /// Scratch: interior residual (then accelerations), boundary values.
    pub(super) ri: Vec<f64>,
    t: Vec<f64>,
    pub(super) ab: Vec<f64>,
    /// Scratch: the condensed boundary residual r_b − Uᵀ E⁻¹ r_I.
    sb: Vec<f64>,
    /// A small link's step as products with constant columns, in place of
    /// the residual and the core solve (see [`Products`]).
    pub(super) products: Option<Products>,
    /// Where the interior's accelerations go: each node's interior
    /// translations (p, v) with its global (u, w), and each interior
    /// rotation with its global θ.
    pub(super) trans: Vec<[usize; 4]>,
    pub(super) rots: Vec<[usize; 2]>,
}

/// Qᵀ B Q for a 2 × 2 node block B of link-frame translations (p, v),
/// with Q = [c s; −s c] taking global (u, w) to them.
#[inline]
fn rotate_block(b: &[[f64; 2]; 2], c: f64, s: f64) -> [[f64; 2]; 2] {
    let [[b00, b01], [b10, b11]] = *b;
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

impl LinkPart {
    pub(super) fn new(
        mesh: &Mesh,
        link: Link,
        cm: f64,
        ck: f64,
        alpha: f64,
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
        let mut cond = Condensed::new(part.ii, &part.ib, nb)?;
        let mut s_full = part.bb;
        for i in 0..nb {
            for j in 0..nb {
                s_full[i * nb + j] -= cond.gram(i, j);
            }
        }
        let s_hat = (0..nb / 2)
            .flat_map(|i| (0..nb / 2).map(move |j| (i, j)))
            .map(|(i, j)| {
                let at = |a: usize, b: usize| s_full[(2 * i + a) * nb + 2 * j + b];
                [[at(0, 0), at(0, 1)], [at(1, 0), at(1, 1)]]
            })
            .collect();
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
        let products = if ni <= PRODUCTS_MAX {
            Products::new(&layout, &node_dofs, &m_e, &k_e, h, &mut cond, alpha)
        } else {
            None
        };
        let mut trans = Vec::new();
        let mut rots = Vec::new();
        for (node, dofs) in node_dofs.iter().enumerate() {
            let role = |k: usize| layout.role(3 * node + k);
            if let (Role::Interior(p), Role::Interior(v)) = (role(0), role(1)) {
                trans.push([p, v, dofs[0], dofs[1]]);
            }
            if let Role::Interior(t) = role(2) {
                rots.push([t, dofs[2]]);
            }
        }
        Ok(LinkPart {
            trans,
            rots,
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
            // Room for the products' padding (see [`Block`]).
            ri: vec![0.0; ni + products.as_ref().map_or(0, |p| p.spill(ni))],
            t: vec![0.0; nb],
            ab: vec![0.0; nb],
            sb: vec![0.0; nb],
            products,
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

    /// E⁻¹ r_I into `ri` and the condensed boundary residual into `sb`:
    /// by the products where the link has them, else by the residual and
    /// the core solve.
    pub(super) fn condense(&mut self, xt: &[f64], vt: &[f64], damping: Rayleigh, f: &LinkField) {
        if let Some(pr) = self.products.as_mut() {
            pr.apply(xt, vt, damping.beta, f, &mut self.ri, &mut self.sb);
            return;
        }
        self.residual(xt, vt, damping, f);
        for (p, &d) in self.layout.interior().iter().enumerate() {
            self.ri[p] = self.r[d];
        }
        let ni = self.layout.interior().len();
        self.cond.solve_core(&mut self.ri[..ni], &mut self.t);
        for ((sb, &d), t) in self.sb.iter_mut().zip(self.layout.boundary()).zip(&self.t) {
            *sb = self.r[d] - t;
        }
    }

    /// Adds this link's condensed boundary matrix and residual, rotated
    /// into the global border DOFs, to `dense` and `rhs`.
    pub(super) fn add_border(
        &self,
        c: f64,
        sn: f64,
        dense: &mut [[f64; BORDER]; BORDER],
        rhs: &mut [f64; BORDER],
    ) {
        let nn = self.bnodes.len();
        for (i, gi) in self.bnodes.iter().enumerate() {
            // The condensed boundary residual r_b − S_bI S_II⁻¹ r_I, to global.
            let o = 2 * i;
            let sv = [self.sb[o], self.sb[o + 1]];
            let g = [c * sv[0] - sn * sv[1], sn * sv[0] + c * sv[1]];
            for (&gi, gv) in gi.iter().zip(g) {
                if gi != NONE {
                    rhs[gi] += gv;
                }
            }
            for (j, gj) in self.bnodes.iter().enumerate() {
                let blk = rotate_block(&self.s_hat[i * nn + j], c, sn);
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
    pub(super) fn boundary_from(&mut self, c: f64, sn: f64, border: &[f64; BORDER]) {
        for (i, gi) in self.bnodes.iter().enumerate() {
            let get = |g: usize| if g == NONE { 0.0 } else { border[g] };
            let (u, w) = (get(gi[0]), get(gi[1]));
            self.ab[2 * i] = c * u + sn * w;
            self.ab[2 * i + 1] = -sn * u + c * w;
        }
    }
}
