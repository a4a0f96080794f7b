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
//! the paper case moves by 1.5e-13 of a column's peak (`tests/reference.rs`).

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::fem::beam::{mul_decoupled, Mat6};
use crate::fem::link::{Kind, LinkLayout, Role};
use crate::fem::mesh::{Link, LinkField, Mesh, FIXED};
use crate::fem::system::{LinearSystem, Rayleigh};
use crate::solver::condensed::{Condensed, DENSE_MAX};
use crate::solver::dense::ldlt_solve;
use crate::solver::newmark::{Newmark, StepFailure};
use crate::solver::panel::Panel;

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
    ri: Vec<f64>,
    t: Vec<f64>,
    ab: Vec<f64>,
    /// Scratch: the condensed boundary residual r_b − Uᵀ E⁻¹ r_I.
    sb: Vec<f64>,
    /// A small link's step as products with constant columns, in place of
    /// the residual and the core solve (see [`Products`]).
    products: Option<Products>,
    /// Where the interior's accelerations go: each node's interior
    /// translations (p, v) with its global (u, w), and each interior
    /// rotation with its global θ.
    trans: Vec<[usize; 4]>,
    rots: Vec<[usize; 2]>,
}

/// A small link's residual and core solve as products with constant
/// matrices. The outputs, E⁻¹ r_I and the condensed boundary residual
/// r_b − Uᵀ E⁻¹ r_I, are linear in the inputs: the link-frame node vector
/// y = βṽ + x̃, the node vector ṽ when α ≠ 0, and the rigid field's a₀
/// along the link, ω², a₀ across it and ω̇ (r = −(K y + α M ṽ + M ẍ₀), and
/// ẍ₀ is linear in those four). So each input's column of outputs is
/// computed once, by the core solve; a step is one matrix-vector product.
/// The axial and bending parts do not couple, so that product is two
/// dense blocks: the axial outputs (interior, then boundary) from the
/// axial inputs (the nodes' p, then a₀ along and ω²), and the bending
/// outputs from the bending inputs (the nodes' (v, θ), then a₀ across and
/// ω̇).
#[derive(Debug, Clone)]
struct Products {
    blocks: [Block; 2],
    /// Whether ṽ is an input (α ≠ 0).
    damped: bool,
    /// The link's nodes.
    nodes: usize,
    /// The nodes whose global DOFs are all free, with them; and those
    /// with some held, with their DOFs ([`FIXED`] where held). A node
    /// held entirely has inputs that stay zero: it is in neither.
    free: Vec<(usize, [usize; 3])>,
    partial: Vec<(usize, [usize; 3])>,
}

/// One dense block of [`Products`]: its rows are a run of consecutive
/// interior DOFs (the layout numbers a link's axial interior DOFs, then
/// its bending ones) followed by boundary DOFs. The panel writes them
/// into `ri` from the run's start, the boundary rows and the padding
/// past the run (`ri` has room): the axial block first, whose rows past
/// its run the bending block's run then overwrites.
#[derive(Debug, Clone)]
struct Block {
    panel: Panel,
    /// The interior rows: `ri[start..start + run]`.
    start: usize,
    run: usize,
    /// The boundary index (into `sb`) of each row after the run.
    tail: Vec<usize>,
    /// Scratch: the inputs.
    inp: Vec<f64>,
}

impl Block {
    /// Each row's sum over the inputs in their order, placed into `ri`
    /// and `sb`.
    #[inline]
    fn apply(&self, ri: &mut [f64], sb: &mut [f64]) {
        self.panel.apply(&self.inp, &mut ri[self.start..]);
        let rest = &ri[self.start + self.run..];
        for (&q, &v) in self.tail.iter().zip(rest) {
            sb[q] = v;
        }
    }
}

/// No border index.
const NONE: usize = usize::MAX;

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
    fn condense(&mut self, xt: &[f64], vt: &[f64], damping: Rayleigh, f: &LinkField) {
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
    fn add_border(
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
    fn boundary_from(&mut self, c: f64, sn: f64, border: &[f64; BORDER]) {
        for (i, gi) in self.bnodes.iter().enumerate() {
            let get = |g: usize| if g == NONE { 0.0 } else { border[g] };
            let (u, w) = (get(gi[0]), get(gi[1]));
            self.ab[2 * i] = c * u + sn * w;
            self.ab[2 * i + 1] = -sn * u + c * w;
        }
    }
}

impl Products {
    /// How far past the interior (`ni` DOFs) the blocks write (their
    /// padding).
    fn spill(&self, ni: usize) -> usize {
        let end = self.blocks.iter().map(|b| b.start + b.panel.padded()).max();
        end.unwrap_or(0).saturating_sub(ni)
    }

    /// The matrices of a link of layout `layout`, element matrices `m_e`,
    /// `k_e` and element length `h`, by its condensed core `cond` (whose
    /// scratch this uses), for mass damping `alpha`; `None` if a part's
    /// interior DOFs are not a run (the link then steps by its element
    /// loop).
    fn new(
        layout: &LinkLayout,
        node_dofs: &[[usize; 3]],
        m_e: &Mat6,
        k_e: &Mat6,
        h: f64,
        cond: &mut Condensed,
        alpha: f64,
    ) -> Option<Self> {
        let n = 3 * (layout.elements() + 1);
        // The link's M and K over all its local DOFs, dense.
        let (mut m, mut k) = (vec![0.0; n * n], vec![0.0; n * n]);
        for e in 0..layout.elements() {
            let o = 3 * e;
            for i in 0..6 {
                for j in 0..6 {
                    m[(o + i) * n + o + j] += m_e[i][j];
                    k[(o + i) * n + o + j] += k_e[i][j];
                }
            }
        }
        let damped = alpha != 0.0;
        // Each block's inputs, as the r of a unit input: −K e_j (zero for a
        // held DOF, whose y is zero), −α M e_j, then −M b for the rigid
        // fields b (ẍ₀ per unit of the scalar, at s = h·node).
        let unit = |a: &[f64], j: usize, scale: f64| -> Vec<f64> {
            if layout.role(j) == Role::Fixed {
                vec![0.0; n]
            } else {
                (0..n).map(|i| scale * a[i * n + j]).collect()
            }
        };
        let rigid = |field: &dyn Fn(usize, f64) -> f64| -> Vec<f64> {
            let b: Vec<f64> = (0..n).map(|d| field(d, h * (d / 3) as f64)).collect();
            (0..n)
                .map(|i| -(0..n).map(|j| m[i * n + j] * b[j]).sum::<f64>())
                .collect()
        };
        let inputs = |axial: bool| -> Vec<Vec<f64>> {
            let dofs: Vec<usize> = (0..n).filter(|d| (d % 3 == 0) == axial).collect();
            let mut r: Vec<Vec<f64>> = dofs.iter().map(|&j| unit(&k, j, -1.0)).collect();
            if damped {
                r.extend(dofs.iter().map(|&j| unit(&m, j, -alpha)));
            }
            if axial {
                r.push(rigid(&|d, _| if d % 3 == 0 { 1.0 } else { 0.0 }));
                r.push(rigid(&|d, s| if d % 3 == 0 { -s } else { 0.0 }));
            } else {
                r.push(rigid(&|d, _| if d % 3 == 1 { 1.0 } else { 0.0 }));
                r.push(rigid(&|d, s| match d % 3 {
                    1 => s,
                    2 => 1.0,
                    _ => 0.0,
                }));
            }
            r
        };
        let (interior, boundary) = (layout.interior(), layout.boundary());
        let (ni, nb) = (interior.len(), boundary.len());
        // Every column's outputs, in the order of `ri` then `sb`.
        let mut column = |r: &[f64]| -> Vec<f64> {
            let mut x: Vec<f64> = interior.iter().map(|&d| r[d]).collect();
            let mut t = vec![0.0; nb];
            cond.solve_core(&mut x, &mut t);
            x.extend(boundary.iter().zip(&t).map(|(&d, t)| r[d] - t));
            x
        };
        let is_axial = |d: usize| d.is_multiple_of(3);
        let mut blocks = Vec::with_capacity(2);
        for axial in [true, false] {
            let cols: Vec<Vec<f64>> = inputs(axial).iter().map(|r| column(r)).collect();
            // Rows: the interior's of this part (a run, as the layout
            // numbers them), then the boundary's.
            let mine: Vec<usize> = (0..ni)
                .filter(|&p| is_axial(interior[p]) == axial)
                .collect();
            let start = mine.first().copied().unwrap_or(0);
            if mine.iter().enumerate().any(|(k, &p)| p != start + k) {
                return None;
            }
            let tail: Vec<usize> = (0..nb)
                .filter(|&q| is_axial(boundary[q]) == axial)
                .collect();
            let outputs: Vec<usize> = mine
                .iter()
                .copied()
                .chain(tail.iter().map(|q| ni + q))
                .collect();
            // The other part's rows take nothing from these inputs.
            debug_assert!((0..ni)
                .filter(|p| !mine.contains(p))
                .chain((0..nb).filter(|q| !tail.contains(q)).map(|q| ni + q))
                .all(|o| cols.iter().all(|c| c[o] == 0.0)));
            let panel = Panel::new(outputs.len(), cols.len(), |i, j| cols[j][outputs[i]]);
            blocks.push(Block {
                inp: vec![0.0; panel.cols()],
                panel,
                start,
                run: mine.len(),
                tail,
            });
        }
        let blocks: [Block; 2] = blocks.try_into().ok()?;
        // The runs tile the interior, axial first (see [`Block`]).
        let [a, b] = &blocks;
        if !(a.start == 0 && b.start == a.run && b.start + b.run == ni) {
            return None;
        }
        let held = |dofs: &[usize; 3]| dofs.iter().filter(|&&d| d == FIXED).count();
        let nodes = node_dofs.iter().copied().enumerate();
        Some(Products {
            blocks,
            damped,
            nodes: node_dofs.len(),
            free: nodes.clone().filter(|(_, d)| held(d) == 0).collect(),
            partial: nodes.filter(|(_, d)| (1..3).contains(&held(d))).collect(),
        })
    }

    /// E⁻¹ r_I into `ri` and r_b − Uᵀ E⁻¹ r_I into `sb`, for the predicted
    /// global state (`xt`, `vt`) of the nodes `node_dofs` and the rigid
    /// field `f`, stiffness damping `beta`.
    #[allow(clippy::too_many_arguments)]
    fn apply(
        &mut self,
        xt: &[f64],
        vt: &[f64],
        beta: f64,
        f: &LinkField,
        ri: &mut [f64],
        sb: &mut [f64],
    ) {
        let get = |a: &[f64], d: usize| if d == FIXED { 0.0 } else { a[d] };
        let (c, sn) = (f.cos, f.sin);
        let nn = self.nodes;
        let [ax, bend] = &mut self.blocks;
        let (ya, yb) = (&mut ax.inp, &mut bend.inp);
        // The node vectors in the link frame: for a free node without the
        // checks for held DOFs (the same numbers).
        let mut put = |o: (usize, usize), k: usize, g: [f64; 3]| {
            ya[o.0 + k] = c * g[0] + sn * g[1];
            yb[o.1 + 2 * k] = -sn * g[0] + c * g[1];
            yb[o.1 + 2 * k + 1] = g[2];
        };
        for &(k, dofs) in &self.free {
            put((0, 0), k, dofs.map(|d| beta * vt[d] + xt[d]));
        }
        for &(k, dofs) in &self.partial {
            put((0, 0), k, dofs.map(|d| beta * get(vt, d) + get(xt, d)));
        }
        let (mut oa, mut ob) = (nn, 2 * nn);
        if self.damped {
            for &(k, dofs) in &self.free {
                put((nn, 2 * nn), k, dofs.map(|d| vt[d]));
            }
            for &(k, dofs) in &self.partial {
                put((nn, 2 * nn), k, dofs.map(|d| get(vt, d)));
            }
            (oa, ob) = (2 * nn, 4 * nn);
        }
        ya[oa] = f.a0_axial;
        ya[oa + 1] = f.ang_vel * f.ang_vel;
        yb[ob] = f.a0_transverse;
        yb[ob + 1] = f.ang_acc;
        ax.apply(ri, sb);
        bend.apply(ri, sb);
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
            part.condense(&self.xt, &self.vt, self.damping, f);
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
            for &[p, v, gu, gw] in &part.trans {
                let (ap, av) = (part.ri[p], part.ri[v]);
                self.an[gu] = c * ap - sn * av;
                self.an[gw] = sn * ap + c * av;
            }
            for &[t, g] in &part.rots {
                self.an[g] = part.ri[t];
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

#[cfg(test)]
mod tests {
    use super::*;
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
