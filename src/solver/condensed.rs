//! Static condensation of a constant core: solving
//!
//! ```text
//! [ E   B ] [x]   [r]
//! [ Bᵀ  D ] [y] = [s],      B = U C
//! ```
//!
//! where the core E (n × n, banded, symmetric positive definite) and the
//! columns U (n × k) never change, and the small border (C: k × m,
//! D: m × m) is given anew at each solve. Eliminating x,
//!
//! ```text
//! (D − Cᵀ Γ C) y = s − Cᵀ Uᵀ E⁻¹ r,     Γ = Uᵀ E⁻¹ U
//! x = E⁻¹ r − (E⁻¹ U) C y
//! ```
//!
//! E is factorised once, and E⁻¹U and Γ are computed once, in
//! [`Condensed::new`]: a solve costs one band back-substitution, k dot
//! products and k updates of length n, and the small m × m system. This
//! module holds the core's part; the formulations assemble the border.
//! Nothing here allocates after `new`.
//!
//! A small core is solved by its inverse, formed once: up to
//! [`DENSE_MAX`] unknowns, the product E⁻¹ r (n² independent multiply-adds)
//! is faster than the band substitution, whose rows wait on each other.
//! Above it the band factor is used, which grows as n. A link's core is
//! block diagonal (axial, then bending), and so is its inverse: each
//! column of the inverse is used over its block only.
//!
//! A column of E⁻¹U is often zero outside a stretch (where E is block
//! diagonal and U's column lives in one block: a link's axial joint DOF
//! never reaches its bending interior, see [`crate::fem::link`]). Each
//! column's dot product and update run over the stretch of its nonzero
//! entries only; the entries left out are exact zeros, so the results
//! are the same numbers.

use std::ops::Range;

use crate::fem::band::{NotPositiveDefinite, SymBand};
use crate::solver::panel::Panel;

/// The largest core solved by its dense inverse (see the module
/// documentation). Measured on KED steps (2026-12-15): the inverse is
/// ~12 % faster at n = 21 (an 8-element rod), ~8 % at n = 45 (16
/// elements), and 43 % slower at n = 93 (32 elements; `cargo bench
/// --bench step`, 3.93 against 2.75 µs).
pub const DENSE_MAX: usize = 48;

/// How the core is solved.
#[derive(Debug, Clone)]
enum Core {
    /// By its band Cholesky factor.
    Band(SymBand),
    /// By its inverse (symmetric, n × n), with a work vector and, per
    /// column, the range of its nonzero entries.
    Dense {
        inv: Vec<f64>,
        work: Vec<f64>,
        spans: Vec<std::ops::Range<usize>>,
        /// The inverse as dense blocks, where its columns fall into runs
        /// with the same span and the runs' spans do not overlap (a link's
        /// axial and bending blocks): each a [`Panel`] from its columns'
        /// entries of r to its rows. `None` otherwise (column by column).
        panels: Option<Vec<CorePanel>>,
    },
}

/// A dense block of the core's inverse: its columns, rows and entries.
#[derive(Debug, Clone)]
struct CorePanel {
    cols: Range<usize>,
    rows: Range<usize>,
    panel: Panel,
}

/// The runs of consecutive columns with the same span, as (columns, rows,
/// their panel) in the order of their rows, if the runs' spans do not
/// overlap; `None` if they do. (A panel writes zeros past its rows, its
/// padding: taken in this order, the next panel writes its own rows over
/// them, and the work vector has room for the last one's.)
fn panels(inv: &[f64], n: usize, spans: &[Range<usize>]) -> Option<Vec<CorePanel>> {
    let mut runs: Vec<(Range<usize>, Range<usize>)> = Vec::new();
    for (j, span) in spans.iter().enumerate() {
        match runs.last_mut() {
            Some((cols, rows)) if rows == span => cols.end = j + 1,
            _ => runs.push((j..j + 1, span.clone())),
        }
    }
    runs.retain(|(_, r)| !r.is_empty());
    runs.sort_by_key(|(_, r)| r.start);
    if runs.windows(2).any(|w| w[0].1.end > w[1].1.start) {
        return None;
    }
    Some(
        runs.into_iter()
            .map(|(cols, rows)| {
                let panel = Panel::new(rows.len(), cols.len(), |i, j| {
                    inv[(cols.start + j) * n + rows.start + i]
                });
                CorePanel { cols, rows, panel }
            })
            .collect(),
    )
}

/// A factorised constant core E with its coupling columns U.
#[derive(Debug, Clone)]
pub struct Condensed {
    core: Core,
    n: usize,
    k: usize,
    /// E⁻¹ U, column-major (column j at `j·n ..`).
    einv_u: Vec<f64>,
    /// Γ = Uᵀ E⁻¹ U, row-major k × k.
    gram: Vec<f64>,
    /// For each column of E⁻¹U, the range holding its nonzero entries.
    spans: Vec<std::ops::Range<usize>>,
}

impl Condensed {
    /// Factorises `e` and precomputes E⁻¹U and Γ for the `k` columns `u`
    /// (column-major, `u.len() == n·k`; a core of dimension 0 is allowed:
    /// then Γ = 0).
    ///
    /// # Errors
    /// [`NotPositiveDefinite`] if E is not.
    ///
    /// # Panics
    /// If `u.len() != n·k`.
    pub fn new(mut e: SymBand, u: &[f64], k: usize) -> Result<Self, NotPositiveDefinite> {
        let n = e.dim();
        assert_eq!(u.len(), n * k, "U must be n × k");
        e.factorize()?;
        let mut einv_u = u.to_vec();
        for j in 0..k {
            e.solve_in_place(&mut einv_u[j * n..(j + 1) * n]);
        }
        let mut gram = vec![0.0; k * k];
        for i in 0..k {
            for j in 0..k {
                gram[i * k + j] = dot(&u[i * n..(i + 1) * n], &einv_u[j * n..(j + 1) * n]);
            }
        }
        symmetrize(&mut gram, k);
        let core = if n <= DENSE_MAX {
            let mut inv = vec![0.0; n * n];
            for (j, col) in inv.chunks_exact_mut(n.max(1)).take(n).enumerate() {
                col[j] = 1.0;
                e.solve_in_place(col);
            }
            symmetrize(&mut inv, n);
            let spans: Vec<Range<usize>> =
                inv.chunks_exact(n.max(1)).take(n).map(nonzero).collect();
            let panels = panels(&inv, n, &spans);
            // Room for the panels' padding past the core.
            let end = panels
                .iter()
                .flatten()
                .map(|p| p.rows.start + p.panel.padded());
            Core::Dense {
                work: vec![0.0; end.max().unwrap_or(0).max(n)],
                panels,
                spans,
                inv,
            }
        } else {
            Core::Band(e)
        };
        let spans = (0..k)
            .map(|j| nonzero(&einv_u[j * n..(j + 1) * n]))
            .collect();
        Ok(Condensed {
            core,
            n,
            k,
            einv_u,
            gram,
            spans,
        })
    }

    /// Dimension n of the core.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number k of coupling columns.
    pub fn columns(&self) -> usize {
        self.k
    }

    /// Γ = Uᵀ E⁻¹ U, entry (i, j).
    #[inline]
    pub fn gram(&self, i: usize, j: usize) -> f64 {
        self.gram[i * self.k + j]
    }

    /// Column j of E⁻¹ U.
    pub fn einv_u(&self, j: usize) -> &[f64] {
        &self.einv_u[j * self.n..(j + 1) * self.n]
    }

    /// `t = Uᵀ E⁻¹ r` (= (E⁻¹U)ᵀ r, E being symmetric), k values; then
    /// `r` is overwritten with E⁻¹ r.
    pub fn solve_core(&mut self, r: &mut [f64], t: &mut [f64]) {
        for ((j, tj), span) in t.iter_mut().enumerate().zip(&self.spans) {
            *tj = dot(&self.einv_u(j)[span.clone()], &r[span.clone()]);
        }
        match &mut self.core {
            Core::Band(e) => e.solve_in_place(r),
            Core::Dense {
                inv,
                work,
                spans,
                panels,
            } => {
                // Column by column: each entry's sum in a fixed order, and
                // the n entries independent of each other. A column is used
                // over its nonzero stretch only (a block-diagonal core has a
                // block-diagonal inverse): the terms left out are exact
                // zeros, so each sum is the same number. By panels where
                // the stretches make blocks: the same sums, in the same
                // order.
                let r = &mut r[..self.n];
                work.fill(0.0);
                if let Some(panels) = panels {
                    for p in panels.iter() {
                        p.panel.apply(&r[p.cols.clone()], &mut work[p.rows.start..]);
                    }
                } else {
                    for ((col, &rj), span) in inv
                        .chunks_exact(self.n.max(1))
                        .zip(r.iter())
                        .zip(spans.iter())
                    {
                        for (w, &a) in work[span.clone()].iter_mut().zip(&col[span.clone()]) {
                            *w += a * rj;
                        }
                    }
                }
                r.copy_from_slice(&work[..self.n]);
            }
        }
    }

    /// `x −= (E⁻¹U) c`, with the k coefficients `c = C y`.
    pub fn back_substitute(&self, x: &mut [f64], c: &[f64]) {
        for ((j, &cj), span) in c.iter().enumerate().zip(&self.spans) {
            if cj != 0.0 {
                let col = &self.einv_u(j)[span.clone()];
                for (xi, ui) in x[span.clone()].iter_mut().zip(col) {
                    *xi -= cj * ui;
                }
            }
        }
    }
}

/// The range of a column's nonzero entries (an empty range at 0 if none).
fn nonzero(col: &[f64]) -> std::ops::Range<usize> {
    let first = col.iter().position(|&v| v != 0.0).unwrap_or(0);
    let last = col.iter().rposition(|&v| v != 0.0).map_or(0, |i| i + 1);
    first..last.max(first)
}

/// Makes the row-major n × n `a`, symmetric in exact arithmetic, so in
/// floating point.
fn symmetrize(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in 0..i {
            let v = 0.5 * (a[i * n + j] + a[j * n + i]);
            a[i * n + j] = v;
            a[j * n + i] = v;
        }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// The condensed solve against a dense solve of the whole bordered
    /// system: a random SPD band core, three columns, a two-unknown border,
    /// with a core small enough for its inverse and one solved by its band
    /// factor. The core is two decoupled blocks, and the first column of U
    /// lives in the first block only, so its E⁻¹U column is zero past it:
    /// its span is checked and the skipped zeros change nothing.
    #[test]
    fn condensed_solve_equals_the_dense_one() {
        for n in [12usize, DENSE_MAX + 12] {
            check_condensed(n);
        }
    }

    /// A core of dimension 0 (a link with no interior): Γ = 0, t = 0.
    #[test]
    fn empty_core_condenses_to_nothing() {
        let mut cond = Condensed::new(SymBand::new(0, 0), &[], 2).unwrap();
        assert_eq!(cond.spans, [0..0, 0..0]);
        assert_eq!(
            [cond.gram(0, 0), cond.gram(1, 0), cond.gram(1, 1)],
            [0.0; 3]
        );
        let mut t = [7.0, 7.0];
        cond.solve_core(&mut [], &mut t);
        assert_eq!(t, [0.0, 0.0]);
        cond.back_substitute(&mut [], &[1.0, 2.0]);
    }

    fn check_condensed(n: usize) {
        let (b, m) = (3usize, 2usize);
        let half = n / 2;
        let mut e = SymBand::new(n, b);
        for i in 0..n {
            for j in i.saturating_sub(b)..i {
                if (i < half) == (j < half) {
                    e.add(i, j, ((i * 5 + j * 3) % 7) as f64 / 7.0 - 0.5);
                }
            }
            e.add(i, i, 2.0 * b as f64 + 1.0);
        }
        let k = 3;
        let u: Vec<f64> = (0..n * k)
            .map(|i| {
                if i >= half && i < n {
                    0.0
                } else {
                    ((i * 13) % 11) as f64 / 11.0 - 0.4
                }
            })
            .collect();
        let c = [[0.3, -1.2], [0.8, 0.1], [-0.5, 0.7]]; // k × m
        let d = [[9.0, 0.4], [0.4, 7.0]];
        let mut cond = Condensed::new(e.clone(), &u, k).unwrap();
        assert_eq!(cond.spans[0], 0..half, "n {n}");
        assert_eq!(cond.spans[1], 0..n, "n {n}");
        match &cond.core {
            Core::Dense { spans, .. } => {
                assert!(n <= DENSE_MAX);
                // The inverse of the two-block core is two blocks.
                assert_eq!(spans[0], 0..half, "n {n}");
                assert_eq!(spans[n - 1], half..n, "n {n}");
            }
            Core::Band(_) => assert!(n > DENSE_MAX),
        }
        // Dense bordered matrix [E, UC; (UC)ᵀ, D].
        let ud = DMatrix::from_fn(n, k, |i, j| u[j * n + i]);
        let cd = DMatrix::from_fn(k, m, |i, j| c[i][j]);
        let bm = &ud * &cd;
        let mut full = DMatrix::zeros(n + m, n + m);
        full.view_mut((0, 0), (n, n)).copy_from(&e.to_dense());
        full.view_mut((0, n), (n, m)).copy_from(&bm);
        full.view_mut((n, 0), (m, n)).copy_from(&bm.transpose());
        full.view_mut((n, n), (m, m))
            .copy_from(&DMatrix::from_fn(m, m, |i, j| d[i][j]));
        let r: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).cos()).collect();
        let s = [0.25, -1.5];
        let rhs = DVector::from_iterator(n + m, r.iter().copied().chain(s));
        let want = full.lu().solve(&rhs).unwrap();
        // Condensed: t, E⁻¹r, the 2 × 2 Schur system, back-substitution.
        let mut x = r.clone();
        let mut t = [0.0; 3];
        cond.solve_core(&mut x, &mut t);
        let mut schur = DMatrix::from_fn(m, m, |i, j| d[i][j]);
        let mut srhs = DVector::from_column_slice(&s);
        for a in 0..m {
            for bb in 0..m {
                for i in 0..k {
                    for j in 0..k {
                        schur[(a, bb)] -= c[i][a] * cond.gram(i, j) * c[j][bb];
                    }
                }
            }
            for i in 0..k {
                srhs[a] -= c[i][a] * t[i];
            }
        }
        let y = schur.cholesky().unwrap().solve(&srhs);
        let coef: Vec<f64> = (0..k)
            .map(|i| (0..m).map(|a| c[i][a] * y[a]).sum())
            .collect();
        cond.back_substitute(&mut x, &coef);
        for i in 0..n {
            assert!((x[i] - want[i]).abs() < 1e-12, "n {n}: x[{i}]");
        }
        for a in 0..m {
            assert!((y[a] - want[n + a]).abs() < 1e-12, "n {n}: y[{a}]");
        }
    }
}
