//! A small link's condensed step as products with constant columns.
//!
//! The interior solve E⁻¹ r_I and the condensed boundary residual
//! r_b − Uᵀ E⁻¹ r_I are linear in the link-frame node vector y = βṽ + x̃,
//! in ṽ when α ≠ 0, and in the rigid field's four scalars (a₀ along the
//! link, ω², a₀ across it, ω̇): each input's column is formed once by the
//! core solve, and a step is one product with those columns
//! ([`crate::solver::panel`]), in two blocks since the axial and bending
//! parts do not couple.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::fem::beam::Mat6;
use crate::fem::link::{LinkLayout, Role};
use crate::fem::mesh::{LinkField, FIXED};
use crate::solver::condensed::Condensed;
use crate::solver::panel::Panel;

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
pub(super) struct Products {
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

impl Products {
    /// How far past the interior (`ni` DOFs) the blocks write (their
    /// padding).
    pub(super) fn spill(&self, ni: usize) -> usize {
        let end = self.blocks.iter().map(|b| b.start + b.panel.padded()).max();
        end.unwrap_or(0).saturating_sub(ni)
    }

    /// The matrices of a link of layout `layout`, element matrices `m_e`,
    /// `k_e` and element length `h`, by its condensed core `cond` (whose
    /// scratch this uses), for mass damping `alpha`; `None` if a part's
    /// interior DOFs are not a run (the link then steps by its element
    /// loop).
    pub(super) fn new(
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
    pub(super) fn apply(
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
