//! An algorithmic mass that cancels Newmark's period error.
//!
//! Newmark's average acceleration (the trapezoidal rule) resolves a mode
//! of frequency ω at step Δt with the discrete frequency
//! (2/Δt) atan(ωΔt/2) = ω (1 − (ωΔt)²/12 + …): the period elongation that
//! is, at the steps a 1-kHz plant runs, nearly all of the coupled model's
//! error in the midspan deflection (docs/performance-log.md). The rule is
//! kept, one solve per step; the inertia term takes
//!
//!   M′ = M − (Δt²/6) K (M + aΔt² K)⁻¹ M,   a = ¼,
//!
//! instead of M. In the modes of (K, M) the correction is diagonal:
//! mode ω's mass becomes m′ = 1 − (t/6)/(1 + a t), t = (ωΔt)², so a
//! resolved mode's frequency rises by (ωΔt)²/12 and the elongation
//! cancels: the discrete frequency is ω (1 + O((ωΔt)⁴)). m′ falls from 1
//! to 1 − 1/(6a) = ⅓ as t grows, so M′ ≥ M/3 at every step (the rule stays
//! unconditionally stable: the undamped rule conserves ½ẋᵀM′ẋ + ½xᵀKx),
//! and the unresolved modes move up, by √3 at most, in the same order:
//! no mode becomes slower. (The banded M − (Δt²/6) K + bΔt⁴ K D⁻¹ K, kept
//! positive by its Δt⁴ term, was tried in a prototype and left out: it
//! makes the unresolved modes heavy, and they fall to a few hundred Hz at
//! 10⁻⁴ s and a few tens at 3·10⁻⁴ s, among the mechanism's own.) The
//! static response (K x = f) is untouched; the damping stays the
//! physical Rayleigh C = αM + βK. M′ is dense over a link's coordinates.

use nalgebra::DMatrix;

/// The filter's a: m′ ≥ 1 − 1/(6a) = ⅓.
const A: f64 = 0.25;

/// A mode's corrected mass m′ = 1 − (t/6)/(1 + a t), t = (ωΔt)², in the
/// modes of (K, M): the rule then steps it as a mode of ωΔt/√m′.
pub fn mass_factor(wh: f64) -> f64 {
    let t = wh * wh;
    1.0 - (t / 6.0) / (1.0 + A * t)
}

/// The mass correction ΔM = M′ − M of a link with mass `m` and stiffness
/// `k` (dense, symmetric, over the same coordinates) at step `dt`.
/// `None` if M + aΔt² K is singular.
pub fn correction(m: &DMatrix<f64>, k: &DMatrix<f64>, dt: f64) -> Option<DMatrix<f64>> {
    let h2 = dt * dt;
    let filter = (m + k * (A * h2)).cholesky()?;
    let dm = k * filter.solve(m) * (-h2 / 6.0);
    Some((&dm + dm.transpose()) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::beam::{local_mass, local_stiffness, BeamProps};

    /// A pinned–pinned beam of `n` elements in bending only (v, θ per
    /// node; v held at both ends), the paper's rod section.
    fn beam(n: usize) -> (DMatrix<f64>, DMatrix<f64>) {
        let props = BeamProps {
            area: 1.225e-4,
            second_moment: 2.726e-9,
            youngs_modulus: 0.71e11,
            density: 2710.0,
        };
        let h = 0.3048 / n as f64;
        let (me, ke) = (local_mass(&props, h), local_stiffness(&props, h));
        // The bending DOFs of the 6 × 6 element (p, v, θ at each node).
        let bend = [1, 2, 4, 5];
        let dofs = 2 * (n + 1);
        let (mut m, mut k) = (DMatrix::zeros(dofs, dofs), DMatrix::zeros(dofs, dofs));
        for e in 0..n {
            for (i, &bi) in bend.iter().enumerate() {
                for (j, &bj) in bend.iter().enumerate() {
                    m[(2 * e + i, 2 * e + j)] += me[bi][bj];
                    k[(2 * e + i, 2 * e + j)] += ke[bi][bj];
                }
            }
        }
        let keep: Vec<usize> = (0..dofs).filter(|&i| i != 0 && i != 2 * n).collect();
        let pick = |a: &DMatrix<f64>| {
            DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])])
        };
        (pick(&m), pick(&k))
    }

    /// The generalized eigenvalues of (a, b), ascending.
    fn eig(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Vec<f64> {
        let linv = b.clone().cholesky().unwrap().l().try_inverse().unwrap();
        let s = &linv * a * linv.transpose();
        let mut v: Vec<f64> = ((&s + s.transpose()) * 0.5)
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// At every step from 10⁻⁸ to 10⁻¹ s on 2, 8 and 32 elements, M/3 ≤ M′
    /// ≤ M (the module documentation's bounds, to round-off) and every
    /// mode of (K, M′) is from 1 to √3 times as fast as the same mode of
    /// (K, M), though −(Δt²/6) K alone turns M′ indefinite there once the
    /// highest mode's ωΔt passes √6.
    #[test]
    fn the_corrected_mass_stays_positive_definite_at_every_step() {
        for n in [2, 8, 32] {
            let (m, k) = beam(n);
            let w_max = eig(&k, &m).last().copied().unwrap().sqrt();
            let mut indefinite_without = false;
            for i in 0..=140 {
                let dt = 10f64.powf(-8.0 + 7.0 * f64::from(i) / 140.0);
                let dm = correction(&m, &k, dt).unwrap();
                let modes = eig(&(&m + &dm), &m);
                assert!(
                    modes[0] >= 1.0 / 3.0 - 1e-9,
                    "n {n}, dt {dt:e}: λ_min(M′, M) {} below ⅓",
                    modes[0]
                );
                assert!(
                    modes[modes.len() - 1] <= 1.0 + 1e-9,
                    "n {n}, dt {dt:e}: λ_max(M′, M) {} above 1",
                    modes[modes.len() - 1]
                );
                // No mode slower than its own, none faster than √3 times:
                // the modes of (K, M′) against those of (K, M), in order.
                let (w, w_mod) = (eig(&k, &m), eig(&k, &(&m + &dm)));
                for (i, (a, b)) in w.iter().zip(&w_mod).enumerate() {
                    let r = (b / a).sqrt();
                    assert!(
                        (1.0 - 1e-9..=3f64.sqrt() + 1e-9).contains(&r),
                        "n {n}, dt {dt:e}, mode {i}: ω′/ω = {r}"
                    );
                }
                let plain = eig(&(&m - &k * (dt * dt / 6.0)), &m)[0];
                if w_max * dt > 6f64.sqrt() * 1.01 {
                    indefinite_without |= plain < 0.0;
                }
            }
            assert!(
                indefinite_without,
                "n {n}: −(Δt²/6) K alone turns M′ indefinite"
            );
        }
    }

    /// The trapezoidal rule's discrete frequency of the first modes,
    /// (2/Δt) atan(ω′Δt/2) with ω′ the modes of (K, M′), against the
    /// exact ω of (K, M) for ωΔt up to 1: the plain rule's error is
    /// (ωΔt)²/12 to its next term; the corrected one's at most (ωΔt)⁴/20
    /// (its series: m′ = 1 − t/6 + a t²/6 − …, t = (ωΔt)², leaves
    /// (1/480 − a/12)(ωΔt)⁴ ≈ −0.019 (ωΔt)⁴), and below a tenth of the
    /// plain one's where ωΔt ≤ 0.2.
    #[test]
    fn the_corrected_mass_cancels_the_period_elongation_to_the_next_order() {
        let (m, k) = beam(8);
        let w = eig(&k, &m).iter().map(|v| v.sqrt()).collect::<Vec<_>>();
        for y in [0.05, 0.1, 0.2, 0.5, 1.0] {
            let dt = y / w[0];
            let dm = correction(&m, &k, dt).unwrap();
            let w_mod = eig(&k, &(&m + &dm))
                .iter()
                .map(|v| v.sqrt())
                .collect::<Vec<_>>();
            for mode in 0..2 {
                let ym = w[mode] * dt;
                if ym > 1.0 {
                    continue;
                }
                let discrete = |om: f64| 2.0 / dt * (om * dt / 2.0).atan();
                let plain = 1.0 - discrete(w[mode]) / w[mode];
                let corrected = (1.0 - discrete(w_mod[mode]) / w[mode]).abs();
                eprintln!("mode {mode}, ωΔt {ym:.3}: plain {plain:.3e}, corrected {corrected:.3e}");
                // 1 − 2 atan(y/2)/y = y²/12 − y⁴/80 + …: the ratio to
                // y²/12 is 1 − 0.15 y² + O(y⁴).
                assert!(
                    (plain / (ym * ym / 12.0) - 1.0).abs() <= 0.16 * ym * ym,
                    "mode {mode}, ωΔt {ym}: plain {plain:e}"
                );
                assert!(
                    corrected <= ym.powi(4) / 20.0,
                    "mode {mode}, ωΔt {ym}: corrected {corrected:e}"
                );
                if ym <= 0.2 {
                    assert!(
                        corrected < 0.1 * plain,
                        "mode {mode}, ωΔt {ym}: corrected {corrected:e}, plain {plain:e}"
                    );
                }
            }
        }
    }
}
