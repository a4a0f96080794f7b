//! A constant dense matrix laid out for its product with vectors, y = A x,
//! the kernel of the condensed steps (the KED links' products, the dense
//! cores' inverses).
//!
//! The rows are summed in passes of up to [`PASS_MAX`] at once, each pass
//! holding its rows' sums in vector registers while it reads each input
//! once: one broadcast, then a multiply and an add per 4 rows. A row's sum
//! runs over the inputs in their order from 0, as a row summed on its own
//! (or a sum of columns, column by column) runs: the same number. The
//! layout is pass-major, then input, then the pass's rows, so that a pass
//! reads its entries in one sweep. The rows are padded to a multiple of 4
//! with zero rows, and a product writes them too (zeros): each pass then
//! stores whole vectors, with no copy of a run of unknown length (which
//! would be a call to memcpy). Nothing allocates after `new`.

/// The most rows one pass sums: six vector accumulators of 4, which with
/// the broadcast input fit the 16 vector registers of AVX2.
pub const PASS_MAX: usize = 24;

/// A rows × cols matrix for y = A x (see the module documentation).
#[derive(Debug, Clone)]
pub struct Panel {
    rows: usize,
    cols: usize,
    /// The rows of each pass, each a multiple of 4 (the last padded with
    /// zero rows).
    passes: Vec<usize>,
    /// The entries: for each pass, for each input, the pass's rows.
    a: Vec<f64>,
}

impl Panel {
    /// The `rows` × `cols` matrix of entries `entry(i, j)`.
    pub fn new(rows: usize, cols: usize, entry: impl Fn(usize, usize) -> f64) -> Self {
        let padded = rows.next_multiple_of(4);
        let mut passes = Vec::new();
        let mut left = padded;
        while left > 0 {
            let n = left.min(PASS_MAX);
            passes.push(n);
            left -= n;
        }
        let mut a = Vec::with_capacity(padded * cols);
        let mut r0 = 0;
        for &n in &passes {
            for j in 0..cols {
                a.extend((r0..r0 + n).map(|i| if i < rows { entry(i, j) } else { 0.0 }));
            }
            r0 += n;
        }
        Panel {
            rows,
            cols,
            passes,
            a,
        }
    }

    /// Rows with the padding: what [`Self::apply`] writes.
    pub fn padded(&self) -> usize {
        self.rows.next_multiple_of(4)
    }

    /// Columns (inputs).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `y = A x`: `x` holds the inputs (`cols` of them), `y` receives the
    /// `rows` sums, then zeros up to [`Self::padded`].
    ///
    /// # Panics
    /// If `x` is shorter than `cols` or `y` than the padded rows.
    #[inline]
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        let (x, y) = (&x[..self.cols], &mut y[..self.padded()]);
        let w = self.cols;
        let (mut off, mut r0) = (0, 0);
        for &n in &self.passes {
            let a = &self.a[off..off + n * w];
            let out = &mut y[r0..r0 + n];
            match n {
                24 => pass::<24>(a, x, out),
                20 => pass::<20>(a, x, out),
                16 => pass::<16>(a, x, out),
                12 => pass::<12>(a, x, out),
                8 => pass::<8>(a, x, out),
                _ => pass::<4>(a, x, out),
            }
            off += n * w;
            r0 += n;
        }
    }
}

/// `out = Σ_j a_j x_j` over the inputs in their order, `N` rows at once
/// (`a`: for each input, its `N` entries; `out`: `N` long).
#[inline(always)]
fn pass<const N: usize>(a: &[f64], x: &[f64], out: &mut [f64]) {
    let (cols, _) = a.as_chunks::<N>();
    let mut acc = [0.0; N];
    for (col, &xj) in cols.iter().zip(x) {
        for i in 0..N {
            acc[i] += col[i] * xj;
        }
    }
    if let Ok(out) = <&mut [f64; N]>::try_from(out) {
        *out = acc;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shape of pass (1 to 61 rows: one to three passes, each size
    /// and padding), against each row summed on its own in the inputs'
    /// order: the same bits; zeros in the padding, nothing past it.
    #[test]
    fn rows_are_their_sums_in_input_order() {
        let entry = |i: usize, j: usize| ((i * 7 + j * 13) % 17) as f64 / 7.0 - 1.1;
        for rows in 1..62 {
            for cols in [1, 5, 20] {
                let p = Panel::new(rows, cols, entry);
                let x: Vec<f64> = (0..cols).map(|j| 0.3 + (j as f64).sin()).collect();
                let mut y = vec![f64::NAN; p.padded() + 1];
                p.apply(&x, &mut y);
                for (i, yi) in y.iter().enumerate().take(rows) {
                    let want = (0..cols).fold(0.0, |s, j| s + entry(i, j) * x[j]);
                    let at = format!("rows {rows} cols {cols} row {i}");
                    assert_eq!(yi.to_bits(), want.to_bits(), "{at}");
                }
                let pad = &y[rows..p.padded()];
                assert!(
                    pad.iter().all(|&v| v == 0.0),
                    "rows {rows}: padding {pad:?}"
                );
                assert!(
                    y[p.padded()].is_nan(),
                    "rows {rows}: wrote past its padding"
                );
            }
        }
    }
}
