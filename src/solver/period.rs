//! An algorithmic mass that cancels Newmark's period error.
//!
//! Newmark's average acceleration (the trapezoidal rule) resolves a mode
//! of frequency ω at step Δt with the discrete frequency
//! (2/Δt) atan(ωΔt/2) = ω (1 − (ωΔt)²/12 + …): the period elongation that
//! is, at the steps a 1-kHz plant runs, nearly all of the coupled model's
//! error in the midspan deflection (docs/performance-log.md). The rule is
//! kept, one solve per step; the inertia term takes an algorithmic mass
//! M′ instead of M, formed once from the link's modes. In a mode of
//! (K, M) of frequency ω the rule steps a mass m′ as a mode of ω/√m′, and
//!
//!   m′ = ((ωΔt/2) / tan(ωΔt/2))²  (= 1 − t/6 + t²/240 + …, t = (ωΔt)²)
//!
//! makes its discrete frequency (2/Δt) atan(ωΔt/(2√m′)) exactly ω: the
//! period elongation is gone, not only its leading term. m′ falls from 1
//! at ωΔt = 0 towards 0 at ωΔt = π, where no mass would do; it is held at
//! [`FLOOR`] = ½ from ωΔt = 1.82 up (3.5 steps a period), the modes no
//! step of a 1-kHz plant resolves. With M = LLᵀ and L⁻¹KL⁻ᵀ = QΛQᵀ,
//!
//!   M′ = M + (LQ) diag(m′ᵢ − 1) (LQ)ᵀ,
//!
//! so M/2 ≤ M′ ≤ M (the rule stays unconditionally stable: undamped, it
//! conserves ½ẋᵀM′ẋ + ½xᵀKx), the modes keep their shapes, and each moves
//! up, by √2 at most, in the same order: no mode becomes slower or passes
//! another. The static response (K x = f) is untouched; the damping stays
//! the physical Rayleigh C = αM + βK. M′ is dense over a link's
//! coordinates.
//!
//! The floor is about the lowest the mechanism bears: the rod's bending
//! couples to its rigid motion, and at ⅓ the mechanism's whole mass
//! turned indefinite at every step tried (2.5·10⁻⁴ to 5·10⁻⁴ s), at ½ at
//! none below 10⁻³ s (docs/performance-log.md). A higher floor narrows
//! the band kept exact (¾: up to ωΔt = 1.25, 5 steps a period) and gained
//! nothing measurable in the midspan deflection (0.079 % RMS at 1/3000 s
//! with both, 0.173 against 0.176 % at 5·10⁻⁴ s). The first filter,
//! m′ = 1 − (t/6)/(1 + t/4), matched the series to its t term only.

use nalgebra::DMatrix;

/// The least mass factor: M′ ≥ M/2.
pub const FLOOR: f64 = 0.5;

/// The mass factor m′ of a mode at ωΔt = `wh`: the trapezoidal rule then
/// steps it at its own frequency, ((ωΔt/2)/tan(ωΔt/2))², held at
/// [`FLOOR`] where that falls below it (and for every `wh` ≥ π, where it
/// has no value).
pub fn mass_factor(wh: f64) -> f64 {
    let x = 0.5 * wh;
    if x < 1e-8 {
        // x/tan x = 1 − x²/3 − …: 1 to rounding.
        return 1.0;
    }
    if x >= std::f64::consts::FRAC_PI_2 {
        return FLOOR;
    }
    let r = x / x.tan();
    (r * r).max(FLOOR)
}

/// The mass correction ΔM = M′ − M of a link with mass `m` and stiffness
/// `k` (dense, symmetric, over the same coordinates) at step `dt`.
/// `None` if M is not positive definite or the modes are not finite.
pub fn correction(m: &DMatrix<f64>, k: &DMatrix<f64>, dt: f64) -> Option<DMatrix<f64>> {
    let l = m.clone().cholesky()?.l();
    // S = L⁻¹ K L⁻ᵀ, by two triangular solves.
    let lk = l.solve_lower_triangular(k)?;
    let s = l.solve_lower_triangular(&lk.transpose())?;
    let eig = ((&s + s.transpose()) * 0.5).symmetric_eigen();
    let b = &l * &eig.eigenvectors;
    // ΔM = B diag(m′ − 1) Bᵀ; a stiffness's rounding can leave a zero
    // mode slightly negative: it is a mode of ω = 0.
    let d = eig
        .eigenvalues
        .map(|lambda| mass_factor(lambda.max(0.0).sqrt() * dt) - 1.0);
    let mut bd = b.clone();
    for (mut col, di) in bd.column_iter_mut().zip(d.iter()) {
        col *= *di;
    }
    let dm = &bd * b.transpose();
    let dm = (&dm + dm.transpose()) * 0.5;
    dm.iter().all(|v| v.is_finite()).then_some(dm)
}

#[cfg(test)]
pub(crate) mod tests {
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
    pub(crate) fn eig(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Vec<f64> {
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

    /// The factor itself: 1 at ωΔt = 0, never rising, the floor from
    /// ωΔt ≈ 1.82 up, and below it the trapezoidal rule's discrete
    /// frequency of the corrected mode, 2 atan(ωΔt/(2√m′)), is ωΔt to
    /// rounding (10⁻¹³: an atan and a tan of arguments up to 1.8); up to
    /// ωΔt = 1, the series 1 − t/6 + t²/240 (t = (ωΔt)²) falls short of it
    /// by its next term, t³/6048 (from (x/tan x)² = 1 − 2x²/3 + x⁴/15 +
    /// 2x⁶/189 + …, x = ωΔt/2), and the ones after it, which add under a
    /// fifth of that there: between nought and t³/5000.
    #[test]
    fn the_mass_factor_gives_the_rule_its_exact_frequency() {
        assert_eq!(mass_factor(0.0), 1.0);
        let mut last = 1.0;
        let mut floored = None;
        for k in 1..=1000 {
            let wh = 0.01 * f64::from(k);
            let m = mass_factor(wh);
            assert!(m <= last && m >= FLOOR, "ωΔt {wh}: m′ {m} after {last}");
            last = m;
            if m > FLOOR {
                let discrete = 2.0 * (wh / (2.0 * m.sqrt())).atan();
                assert!((discrete - wh).abs() <= 1e-13 * wh, "ωΔt {wh}: {discrete}");
                let t = wh * wh;
                let series = 1.0 - t / 6.0 + t * t / 240.0;
                if wh <= 1.0 {
                    assert!(
                        (-1e-15..=t * t * t / 5000.0).contains(&(m - series)),
                        "ωΔt {wh}: {m} against {series}"
                    );
                }
            } else {
                floored.get_or_insert(wh);
            }
        }
        let from = floored.expect("the floor is reached");
        assert!((1.82..=1.83).contains(&from), "floored from ωΔt {from}");
    }

    /// At every step from 10⁻⁸ to 10⁻¹ s on 2, 8 and 32 elements,
    /// M/2 ≤ M′ ≤ M (the module documentation's bounds, to rounding), the
    /// floor is reached at the larger steps, and every mode of (K, M′) is
    /// from 1 to √2 times as fast as the same mode of (K, M), in order.
    #[test]
    fn the_corrected_mass_stays_within_its_bounds_at_every_step() {
        for n in [2, 8, 32] {
            let (m, k) = beam(n);
            let w = eig(&k, &m);
            let mut floor_reached = false;
            for i in 0..=140 {
                let dt = 10f64.powf(-8.0 + 7.0 * f64::from(i) / 140.0);
                let dm = correction(&m, &k, dt).unwrap();
                let modes = eig(&(&m + &dm), &m);
                assert!(
                    modes[0] >= FLOOR - 1e-9,
                    "n {n}, dt {dt:e}: λ_min(M′, M) {} below the floor",
                    modes[0]
                );
                assert!(
                    modes[modes.len() - 1] <= 1.0 + 1e-9,
                    "n {n}, dt {dt:e}: λ_max(M′, M) {} above 1",
                    modes[modes.len() - 1]
                );
                floor_reached |= modes[0] <= FLOOR + 1e-9;
                let w_mod = eig(&k, &(&m + &dm));
                for (i, (a, b)) in w.iter().zip(&w_mod).enumerate() {
                    let r = (b / a).sqrt();
                    assert!(
                        (1.0 - 1e-9..=2f64.sqrt() + 1e-9).contains(&r),
                        "n {n}, dt {dt:e}, mode {i}: ω′/ω = {r}"
                    );
                }
            }
            assert!(floor_reached, "n {n}: the floor never binds");
        }
    }

    /// The trapezoidal rule's discrete frequency of the first modes,
    /// (2/Δt) atan(ω′Δt/2) with ω′ the modes of (K, M′), against the
    /// exact ω of (K, M) for ωΔt up to 3: the plain rule's error is
    /// (ωΔt)²/12 to its next term; the corrected one's is nought to
    /// rounding (10⁻⁹: the eigenvalues of the 8-element beam's lowest
    /// modes carry ~10⁻¹² of their own, the conditioning of its mass and
    /// stiffness) where the mode is above the floor, and between nought
    /// and the plain one's where it is held there.
    #[test]
    fn the_corrected_mass_cancels_the_period_elongation() {
        let (m, k) = beam(8);
        let w = eig(&k, &m).iter().map(|v| v.sqrt()).collect::<Vec<_>>();
        let mut floored = 0;
        for y in [0.05, 0.1, 0.2, 0.5, 1.0, 1.5, 1.8, 2.5, 3.0] {
            let dt = y / w[0];
            let dm = correction(&m, &k, dt).unwrap();
            let w_mod = eig(&k, &(&m + &dm))
                .iter()
                .map(|v| v.sqrt())
                .collect::<Vec<_>>();
            for mode in 0..2 {
                let ym = w[mode] * dt;
                let discrete = |om: f64| 2.0 / dt * (om * dt / 2.0).atan();
                let plain = 1.0 - discrete(w[mode]) / w[mode];
                let corrected = 1.0 - discrete(w_mod[mode]) / w[mode];
                eprintln!("mode {mode}, ωΔt {ym:.3}: plain {plain:.3e}, corrected {corrected:.3e}");
                if ym <= 1.0 {
                    // 1 − 2 atan(y/2)/y = y²/12 − y⁴/80 + …: the ratio to
                    // y²/12 is 1 − 0.15 y² + O(y⁴).
                    assert!(
                        (plain / (ym * ym / 12.0) - 1.0).abs() <= 0.16 * ym * ym,
                        "mode {mode}, ωΔt {ym}: plain {plain:e}"
                    );
                }
                if mass_factor(ym) > FLOOR {
                    assert!(
                        corrected.abs() <= 1e-9,
                        "mode {mode}, ωΔt {ym}: corrected {corrected:e}"
                    );
                } else {
                    floored += 1;
                    assert!(
                        corrected > 0.0 && corrected < plain,
                        "mode {mode}, ωΔt {ym}: corrected {corrected:e}, plain {plain:e}"
                    );
                }
            }
        }
        assert!(floored >= 3, "the floor's case is tried: {floored}");
    }
}
