//! Symmetric band matrices and their in-place Cholesky factorisation.
//!
//! The mechanism's DOFs are numbered along the kinematic chain, so an
//! element couples only DOFs at most `b` apart (the half bandwidth, 6 for
//! the slider-crank). Storing the lower band, `n (b + 1)` numbers, the
//! Cholesky factor L Lᵀ = A costs `n b²` operations and keeps the band: the
//! per-step cost of the solver grows linearly with the number of DOFs.
//! Nothing here allocates after [`SymBand::new`].

// Band algorithms index several arrays with offset arithmetic; iterator
// chains would hide the textbook loops.
#![allow(clippy::needless_range_loop)]

/// The factorisation met a pivot that is not positive (or not finite).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("matrix is not positive definite: pivot {pivot} at row {row}")]
pub struct NotPositiveDefinite {
    /// Row of the failing pivot.
    pub row: usize,
    /// Its value before the square root.
    pub pivot: f64,
}

/// A symmetric `n × n` matrix with half bandwidth `b`, lower band stored.
#[derive(Debug, Clone, PartialEq)]
pub struct SymBand {
    n: usize,
    b: usize,
    /// Row `i` holds columns `i − b ..= i` at offsets `0 ..= b`.
    data: Vec<f64>,
    /// After [`SymBand::factorize`]: 1 / L[i][i], so that the solves
    /// multiply (a division would sit on the substitution's critical path).
    inv_diag: Vec<f64>,
}

impl SymBand {
    /// A zero matrix.
    pub fn new(n: usize, b: usize) -> Self {
        SymBand {
            n,
            b,
            data: vec![0.0; n * (b + 1)],
            inv_diag: vec![0.0; n],
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Half bandwidth.
    pub fn half_bandwidth(&self) -> usize {
        self.b
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.data.fill(0.0);
    }

    #[inline]
    fn idx(&self, i: usize, j: usize) -> usize {
        debug_assert!(j <= i && i - j <= self.b && i < self.n);
        i * (self.b + 1) + (j + self.b - i)
    }

    /// Entry (i, j) of the symmetric matrix (zero outside the band).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.b {
            0.0
        } else {
            self.data[self.idx(i, j)]
        }
    }

    /// Adds `v` to entries (i, j) and (j, i).
    ///
    /// # Panics
    /// In debug builds, if (i, j) lies outside the band.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        let k = self.idx(i, j);
        self.data[k] += v;
    }

    /// `self = a·x + b·y` entry by entry (same shape).
    pub fn set_combination(&mut self, a: f64, x: &SymBand, b: f64, y: &SymBand) {
        debug_assert!(x.n == self.n && y.n == self.n && x.b == self.b && y.b == self.b);
        for ((d, xv), yv) in self.data.iter_mut().zip(&x.data).zip(&y.data) {
            *d = a * xv + b * yv;
        }
    }

    /// Storage index of entry (i, j) (either order) for [`SymBand::add_at`],
    /// or `None` outside the band. Lets an assembly precompute where each
    /// element entry goes.
    pub fn index_of(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        (i < self.n && i - j <= self.b).then(|| self.idx(i, j))
    }

    /// Adds `v` at a storage index from [`SymBand::index_of`].
    #[inline]
    pub fn add_at(&mut self, index: usize, v: f64) {
        self.data[index] += v;
    }

    /// `y = A x`.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        // The mechanism's band is 6 wide in the global DOFs and 5 in a
        // link's own: a constant lets the compiler unroll the short loops.
        match self.b {
            5 => mul_vec_impl(&self.data, self.n, 5, x, y),
            6 => mul_vec_impl(&self.data, self.n, 6, x, y),
            b => mul_vec_impl(&self.data, self.n, b, x, y),
        }
    }

    /// Overwrites the lower band with its Cholesky factor L (A = L Lᵀ).
    ///
    /// # Errors
    /// [`NotPositiveDefinite`] at the first non-positive or non-finite pivot;
    /// the matrix content is then unspecified.
    pub fn factorize(&mut self) -> Result<(), NotPositiveDefinite> {
        let inv = &mut self.inv_diag;
        match self.b {
            5 => factorize_impl(&mut self.data, inv, self.n, 5),
            6 => factorize_impl(&mut self.data, inv, self.n, 6),
            b => factorize_impl(&mut self.data, inv, self.n, b),
        }
    }

    /// Solves L Lᵀ x = rhs in place, after [`SymBand::factorize`].
    pub fn solve_in_place(&self, x: &mut [f64]) {
        let x = &mut x[..self.n];
        match self.b {
            3 => solve_fixed::<3>(&self.data, &self.inv_diag, x),
            5 => solve_fixed::<5>(&self.data, &self.inv_diag, x),
            6 => solve_fixed::<6>(&self.data, &self.inv_diag, x),
            b => solve_impl(&self.data, &self.inv_diag, self.n, b, x),
        }
    }

    /// The full symmetric matrix as a dense nalgebra matrix.
    pub fn to_dense(&self) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }
}

// The kernels below rely on the storage padding (row i's offsets before
// b − i, columns < 0) being zero: `new` and `clear` zero it and nothing
// writes it, so sums may run over the whole stored row.

#[inline(always)]
fn mul_vec_impl(data: &[f64], n: usize, b: usize, x: &[f64], y: &mut [f64]) {
    let (x, y) = (&x[..n], &mut y[..n]);
    y.fill(0.0);
    for (i, row) in data.chunks_exact(b + 1).enumerate() {
        let j0 = i.saturating_sub(b);
        let (lower, diag) = row.split_at(b);
        let lower = &lower[j0 + b - i..];
        let xi = x[i];
        let mut acc = diag[0] * xi;
        for ((a, xj), yj) in lower.iter().zip(&x[j0..i]).zip(&mut y[j0..i]) {
            acc += a * xj;
            *yj += a * xi;
        }
        y[i] += acc;
    }
}

#[inline(always)]
fn factorize_impl(
    data: &mut [f64],
    inv_diag: &mut [f64],
    n: usize,
    b: usize,
) -> Result<(), NotPositiveDefinite> {
    let w = b + 1;
    for j in 0..n {
        let (head, tail) = data.split_at_mut((j + 1) * w);
        let row_j = &mut head[j * w..];
        // L[j][k] sits at offset k + b − j; padding (k < 0) is zero.
        let d = row_j[b] - row_j[..b].iter().map(|l| l * l).sum::<f64>();
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite { row: j, pivot: d });
        }
        let ljj = d.sqrt();
        row_j[b] = ljj;
        let inv = 1.0 / ljj;
        inv_diag[j] = inv;
        let row_j = &*row_j;
        for (r1, row_i) in tail.chunks_exact_mut(w).take(b.min(n - 1 - j)).enumerate() {
            // Row i = j + r: L[i][k] at offset k + b − i = (k + b − j) − r.
            let r = r1 + 1;
            let dot: f64 = row_i[..b - r]
                .iter()
                .zip(&row_j[r..b])
                .map(|(a, c)| a * c)
                .sum();
            row_i[b - r] = (row_i[b - r] - dot) * inv;
        }
    }
    Ok(())
}

#[inline(always)]
fn solve_impl(data: &[f64], inv: &[f64], n: usize, b: usize, x: &mut [f64]) {
    let w = b + 1;
    let x = &mut x[..n];
    // Forward: L y = rhs.
    for (i, row) in data.chunks_exact(w).enumerate() {
        let k0 = i.saturating_sub(b);
        let (done, rest) = x.split_at_mut(i);
        let dot: f64 = row[k0 + b - i..b]
            .iter()
            .zip(&done[k0..])
            .map(|(a, c)| a * c)
            .sum();
        rest[0] = (rest[0] - dot) * inv[i];
    }
    // Backward: Lᵀ x = y, column-oriented so rows are read contiguously.
    for (i, row) in data.chunks_exact(w).enumerate().rev() {
        let xi = x[i] * inv[i];
        x[i] = xi;
        let k0 = i.saturating_sub(b);
        for (xk, l) in x[k0..i].iter_mut().zip(&row[k0 + b - i..b]) {
            *xk -= l * xi;
        }
    }
}

/// [`solve_impl`] for a half bandwidth known at compile time: past the
/// first B rows every row is a fixed-length dot product, unrolled.
#[inline(always)]
fn solve_fixed<const B: usize>(data: &[f64], inv: &[f64], x: &mut [f64]) {
    let n = inv.len();
    let w = B + 1;
    let head = n.min(B);
    // Forward: L y = rhs; the first rows are short (their padding is zero).
    for i in 0..head {
        let row = &data[i * w..i * w + B];
        let mut s = x[i];
        for k in 0..i {
            s -= row[B - i + k] * x[k];
        }
        x[i] = s * inv[i];
    }
    for i in head..n {
        let row: &[f64; B] = data[i * w..i * w + B].try_into().expect("row of B");
        let prev: &[f64; B] = x[i - B..i].try_into().expect("B values");
        let mut s = x[i];
        for k in 0..B {
            s -= row[k] * prev[k];
        }
        x[i] = s * inv[i];
    }
    // Backward: Lᵀ x = y, column by column.
    for i in (head..n).rev() {
        let xi = x[i] * inv[i];
        x[i] = xi;
        let row: &[f64; B] = data[i * w..i * w + B].try_into().expect("row of B");
        let prev: &mut [f64; B] = (&mut x[i - B..i]).try_into().expect("B values");
        for k in 0..B {
            prev[k] -= row[k] * xi;
        }
    }
    for i in (0..head).rev() {
        let xi = x[i] * inv[i];
        x[i] = xi;
        let row = &data[i * w..i * w + B];
        for k in 0..i {
            x[k] -= row[B - i + k] * xi;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A diagonally dominant SPD band matrix with deterministic entries.
    fn sample(n: usize, b: usize) -> SymBand {
        let mut a = SymBand::new(n, b);
        for i in 0..n {
            for j in i.saturating_sub(b)..i {
                a.add(i, j, ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.5);
            }
        }
        for i in 0..n {
            a.add(i, i, 2.0 * b as f64 + 1.0);
        }
        a
    }

    /// The band solve against nalgebra's dense LU of the same matrix.
    #[test]
    fn band_cholesky_solves_like_dense_lu() {
        // Including the fixed-bandwidth kernels (3, 5, 6) with n below and above B.
        for (n, b) in [
            (1usize, 0usize),
            (9, 6),
            (40, 6),
            (4, 6),
            (20, 5),
            (3, 5),
            (30, 3),
            (4, 3),
            (5, 8),
        ] {
            let b: usize = b.min(n - 1);
            let a = sample(n, b);
            let dense = a.to_dense();
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let expected = dense
                .clone()
                .lu()
                .solve(&DVector::from_vec(rhs.clone()))
                .unwrap();
            let mut f = a.clone();
            f.factorize().unwrap();
            let mut x = rhs.clone();
            f.solve_in_place(&mut x);
            for i in 0..n {
                // Condition number < 10 for these diagonally dominant matrices.
                assert!((x[i] - expected[i]).abs() < 1e-13, "n={n} b={b} i={i}");
            }
            // And the product.
            let mut y = vec![0.0; n];
            a.mul_vec(&x, &mut y);
            let yd = &dense * DVector::from_vec(x.clone());
            for i in 0..n {
                assert!((y[i] - yd[i]).abs() < 1e-12);
                assert!((y[i] - rhs[i]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn indefinite_matrix_is_reported() {
        let mut a = SymBand::new(3, 1);
        a.add(0, 0, 1.0);
        a.add(1, 0, 2.0);
        a.add(1, 1, 1.0);
        a.add(2, 2, 1.0);
        let err = a.factorize().unwrap_err();
        assert_eq!(err.row, 1);
        assert!(err.pivot < 0.0);
        let mut nan = SymBand::new(2, 1);
        nan.add(0, 0, f64::NAN);
        assert!(nan.factorize().is_err());
    }

    #[test]
    fn to_dense_is_symmetric_and_zero_outside_band() {
        let a = sample(10, 2);
        let d: DMatrix<f64> = a.to_dense();
        assert_eq!(d, d.transpose());
        assert_eq!(d[(9, 0)], 0.0);
    }
}
