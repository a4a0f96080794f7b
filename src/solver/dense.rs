//! Small dense symmetric positive definite systems, N known at compile
//! time: the joint (border) systems left after static condensation.
//!
//! They are solved by LDLᵀ with the reciprocals of D kept: each of the N
//! pivots costs one division, and the substitutions only multiply. The
//! Cholesky form L Lᵀ would put a square root and a division on the
//! critical path of every column and a division on every row of both
//! substitutions; at N = 4 or 6 that latency, not the arithmetic, is the
//! cost of the solve.

use crate::fem::band::NotPositiveDefinite;

/// Solves `a x = b` in place (x in `b`) for a symmetric positive definite
/// `a`, of which the lower triangle is read and overwritten with L.
///
/// # Errors
/// [`NotPositiveDefinite`] at the first pivot of D that is not positive
/// and finite; `a` and `b` are then unspecified.
// Triangular kernels index rows and columns of the same arrays.
#[allow(clippy::needless_range_loop)]
// Inlined into each caller, as it was while each N had one: a call costs
// the coupled step's hub solve ~4 % of the step (measured, 2026-12-20).
#[inline(always)]
pub fn ldlt_solve<const N: usize>(
    a: &mut [[f64; N]; N],
    b: &mut [f64; N],
) -> Result<(), NotPositiveDefinite> {
    let (mut dk, mut inv_d) = ([0.0; N], [0.0; N]);
    for j in 0..N {
        // v_k = L[j][k] d_k, then d_j = a_jj − Σ L[j][k] v_k.
        let mut v = [0.0; N];
        let mut d = a[j][j];
        for k in 0..j {
            v[k] = a[j][k] * dk[k];
            d -= a[j][k] * v[k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(NotPositiveDefinite { row: j, pivot: d });
        }
        dk[j] = d;
        inv_d[j] = 1.0 / d;
        for i in j + 1..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * v[k];
            }
            a[i][j] = s * inv_d[j];
        }
    }
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s;
    }
    for i in (0..N).rev() {
        let mut s = b[i] * inv_d[i];
        for k in i + 1..N {
            s -= a[k][i] * b[k];
        }
        b[i] = s;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// On SPD matrices of both sizes in use, built from a known solution, with
    /// condition numbers up to ~10¹⁰ (a joint system mixes stiff axial and
    /// soft bending terms): the residual is at round-off of ‖a‖‖x‖.
    #[test]
    fn solves_scaled_spd_systems() {
        fn check<const N: usize>(scale: f64) {
            let g = DMatrix::from_fn(N, N, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
            let mut a = &g * g.transpose() + DMatrix::identity(N, N);
            for i in 0..N {
                let f = scale.powi(i as i32);
                a.row_mut(i).scale_mut(f);
                a.column_mut(i).scale_mut(f);
            }
            let want = DVector::from_fn(N, |i, _| (i as f64 * 0.9).cos() / scale.powi(i as i32));
            let rhs = &a * &want;
            let mut m: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|j| a[(i, j)]));
            let mut b: [f64; N] = std::array::from_fn(|i| rhs[i]);
            ldlt_solve(&mut m, &mut b).unwrap();
            let x = DVector::from_column_slice(&b);
            let r = (&a * &x - &rhs).norm();
            assert!(r <= 1e-14 * a.norm() * x.norm(), "N {N} scale {scale}: {r}");
            // The symmetric scaling leaves LDLᵀ's relative arithmetic as
            // it is: the solution itself is found to round-off as well.
            let unscaled = DVector::from_fn(N, |i, _| x[i] * scale.powi(i as i32));
            let want = DVector::from_fn(N, |i, _| want[i] * scale.powi(i as i32));
            assert!(
                (&unscaled - &want).norm() <= 1e-12 * want.norm(),
                "N {N} scale {scale}"
            );
        }
        for scale in [1.0, 3.0, 10.0] {
            check::<4>(scale);
            check::<6>(scale);
        }
    }

    /// A matrix with a non-positive pivot is refused at that pivot.
    #[test]
    fn indefinite_is_refused() {
        let mut a = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let err = ldlt_solve(&mut a, &mut [1.0; 3]).unwrap_err();
        assert_eq!(err.row, 1);
        assert!(err.pivot < 0.0);
        let mut nan = [[f64::NAN]];
        assert!(ldlt_solve(&mut nan, &mut [1.0]).is_err());
    }
}
