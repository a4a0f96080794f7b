//! The learnt part of Newton's start: the recurrence of the quadratic
//! extrapolation's own errors.
//!
//! Newton starts each step from z̈ extrapolated from the last three
//! steps, z̈⁰ₙ₊₁ = 3z̈ₙ − 3z̈ₙ₋₁ + z̈ₙ₋₂, whose error eₙ₊₁ = z̈ₙ₊₁ − z̈⁰ₙ₊₁
//! is O(Δt³) where the motion is smooth. A mode that rings makes the
//! errors follow a linear recurrence,
//!
//!   eₙ₊₁ ≈ c₁ eₙ + c₂ eₙ₋₁ + c₃ eₙ₋₂ + c₄ eₙ₋₃,
//!
//! of order two per mode (c₁ = 2ρ cos Ω, c₂ = −ρ², for the mode's step
//! frequency Ω and decay ρ). The coefficients are the least-squares fit
//! over all coordinates and past steps with forgetting factor f,
//!
//!   A c = b,  A = Σₛ fⁿ⁻ˢ hₛ hₛᵀ,  b = Σₛ fⁿ⁻ˢ eₛ hₛ,
//!
//! hₛ = (eₛ₋₁, …, eₛ₋₄) the lagged errors, and the start becomes
//! z̈⁰ₙ₊₁ + Σⱼ cⱼ eₙ₊₁₋ⱼ.

// Small dense kernels index several arrays with the same offsets.
#![allow(clippy::needless_range_loop)]

use crate::solver::dense::ldlt_solve;

/// The errors of the quadratic extrapolation of z̈ and the recurrence
/// they follow: eₙ₊₁ ≈ c₁ eₙ + … + c₄ eₙ₋₃, fitted by least squares over
/// all coordinates and the past steps, each step's weight [`FORGET`]
/// times the next one's. A ringing mode's accelerations follow a
/// recurrence of order two (c₁ = 2ρ cos Ω, c₂ = −ρ² for its frequency Ω
/// and decay ρ per step), two modes one of order four, and so do the
/// extrapolation's errors of them, which the fitted recurrence then
/// predicts; where the motion is smooth the errors are O(Δt³), and so is
/// the term added. The errors are those of the extrapolation, not of
/// Newton's start: the recurrence never feeds back on itself, and a poor
/// fit costs iterations (the stopping rule still decides when a step is
/// done), not accuracy.
#[derive(Debug, Clone)]
pub(super) struct Ringing {
    /// The last errors per coordinate, newest first from `head`: lag j
    /// (eₙ₋ⱼ) is `history[(head + j) % ORDER]`, so a step overwrites the
    /// oldest in place.
    history: [Vec<f64>; ORDER],
    head: usize,
    /// The last step's quadratic extrapolation (of this step's z̈).
    last: Vec<f64>,
    /// The normal equations: A = Σ fⁿ⁻ˢ hₛ hₛᵀ over the histories hₛ
    /// (lower triangle), b = Σ fⁿ⁻ˢ eₛ hₛ. A's rows past the first are
    /// the last step's A shifted (each lag one step older), so a step adds
    /// ORDER + 1 sums over the coordinates, not ORDER(ORDER + 3)/2.
    a: [[f64; ORDER]; ORDER],
    b: [f64; ORDER],
    /// Σ fⁿ⁻ˢ eₛ², the next step's A₀₀.
    e_e: f64,
}

/// The recurrence's order: two ringing modes. Under node_bench's command
/// on config/hil.yaml (20 000 ticks of `examples/ticks`, the fit solved at
/// every step; README, Performance), order 2 took 1.33 Newton iterations
/// per step, 3 took 1.36, 4 took 1.11, 5 and 6 1.12–1.15.
pub(super) const ORDER: usize = 4;

/// The weight of the previous step's terms in [`Ringing`]'s sums: a
/// memory of ~1.4 steps, short against a mode that rings for tens of
/// steps. Of 0.2–0.6 tried at order 4 on config/hil.yaml, 0.2–0.3 took
/// the fewest iterations (1.105, against 1.130 at 0.6).
const FORGET: f64 = 0.3;

/// |cⱼ| ≤ C(4, j), which the coefficients of a recurrence that does not
/// grow (its roots in the unit disc) satisfy: a fit past it is clamped.
const BINOMIAL: [f64; ORDER] = [4.0, 6.0, 4.0, 1.0];

impl Ringing {
    pub(super) fn new(n: usize) -> Self {
        Ringing {
            history: std::array::from_fn(|_| vec![0.0; n]),
            head: 0,
            last: vec![0.0; n],
            a: [[0.0; ORDER]; ORDER],
            b: [0.0; ORDER],
            e_e: 0.0,
        }
    }

    /// At a start from z̈: no errors yet (the extrapolation holds z̈).
    pub(super) fn reset(&mut self, zdd: &[f64]) {
        for h in &mut self.history {
            h.fill(0.0);
        }
        self.last.copy_from_slice(zdd);
        self.a = [[0.0; ORDER]; ORDER];
        self.b = [0.0; ORDER];
        self.e_e = 0.0;
    }

    /// Takes the committed z̈ (the last step's result): its extrapolation's
    /// error joins the sums and the history, and the fitted coefficients
    /// come back; zeros, the plain extrapolation, where the fit is
    /// singular or not finite, or where no error exceeds `negligible` (the
    /// fit is then not solved for: it could not save an iteration).
    pub(super) fn learn(&mut self, zdd: &[f64], negligible: f64) -> [f64; ORDER] {
        let n = zdd.len();
        // This step's A is the last step's with each lag one step older,
        // its first row and column the last step's b and Σ fⁿ⁻ˢ eₛ².
        for j in (1..ORDER).rev() {
            for k in 1..=j {
                self.a[j][k] = self.a[j - 1][k - 1];
            }
            self.a[j][0] = self.b[j - 1];
        }
        self.a[0][0] = self.e_e;
        let mut eh = [0.0; ORDER];
        let (mut e_e, mut largest) = (0.0, 0.0f64);
        // The lags newest first; the oldest takes this step's error.
        let [h0, h1, h2, h3] = newest_first(self.history.each_mut(), self.head);
        let (h0, h1, h2, h3) = (&h0[..n], &h1[..n], &h2[..n], &mut h3[..n]);
        let last = &self.last[..n];
        for i in 0..n {
            let e = zdd[i] - last[i];
            eh[0] += e * h0[i];
            eh[1] += e * h1[i];
            eh[2] += e * h2[i];
            eh[3] += e * h3[i];
            e_e += e * e;
            largest = largest.max(e.abs());
            h3[i] = e;
        }
        self.head = (self.head + ORDER - 1) % ORDER;
        for j in 0..ORDER {
            self.b[j] = FORGET * self.b[j] + eh[j];
        }
        self.e_e = FORGET * self.e_e + e_e;
        // f64::max passes over a NaN error; the sums then hold it, and the
        // solve below refuses the fit.
        if largest <= negligible {
            return [0.0; ORDER];
        }
        // A ridge of 1e-12 of A's trace keeps a fit whose histories are
        // nearly dependent (a single mode, which order 2 would fit)
        // defined; with no history at all the first pivot is 0 and the
        // solve refuses it (false also where a sum is NaN).
        let mut a = self.a;
        let trace: f64 = (0..ORDER).map(|j| a[j][j]).sum();
        for j in 0..ORDER {
            a[j][j] += 1e-12 * trace;
        }
        fit(&mut a, self.b)
    }

    /// The errors eₙ, …, eₙ₋₃ (newest first) and the extrapolation to be
    /// told of this step's.
    pub(super) fn lags_and_last(&mut self) -> ([&[f64]; ORDER], &mut [f64]) {
        let lags = newest_first(self.history.each_ref(), self.head);
        (lags.map(Vec::as_slice), &mut self.last)
    }
}

/// The history's rows from `head` on, cyclically (`rotate_left` by a
/// variable amount is a call to a general rotation).
fn newest_first<T>([r0, r1, r2, r3]: [T; ORDER], head: usize) -> [T; ORDER] {
    match head {
        0 => [r0, r1, r2, r3],
        1 => [r1, r2, r3, r0],
        2 => [r2, r3, r0, r1],
        _ => [r3, r0, r1, r2],
    }
}

/// The recurrence's coefficients from its normal equations (A's lower
/// triangle, b), each clamped to its bound; zeros where A is not positive
/// definite or the result is not finite. Not inlined: it runs only where
/// the errors are not negligible, and a second inlined copy of the 4 × 4
/// solve would leave the hub's in `Coupled::correct` a call.
#[inline(never)]
fn fit(a: &mut [[f64; ORDER]; ORDER], mut c: [f64; ORDER]) -> [f64; ORDER] {
    if ldlt_solve(a, &mut c).is_err() || !c.iter().all(|v| v.is_finite()) {
        return [0.0; ORDER];
    }
    std::array::from_fn(|j| c[j].clamp(-BINOMIAL[j], BINOMIAL[j]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Errors that are two decaying modes per coordinate, of amplitudes
    /// and phases varying with the coordinate: eₖ = Σ ρᵐᵏ cos(Ωₘk + φᵢₘ).
    fn two_modes(k: usize, i: usize) -> f64 {
        let (k, i) = (k as f64, i as f64);
        (1.0 + 0.3 * i) * 0.97f64.powf(k) * (1.0 * k + 0.4 * i).cos()
            + (0.5 - 0.1 * i) * 0.9f64.powf(k) * (2.6 * k + 1.1 * i).cos()
    }

    /// Feeds `Ringing` the z̈ whose extrapolation errors are `error(k, i)`
    /// (the extrapolation it was told of held at 0) and returns, after
    /// each step, the coefficients fitted.
    fn feed(
        n: usize,
        steps: usize,
        error: impl Fn(usize, usize) -> f64,
    ) -> (Ringing, Vec<[f64; ORDER]>) {
        let mut r = Ringing::new(n);
        r.reset(&vec![0.0; n]);
        let mut fits = Vec::new();
        for k in 0..steps {
            let zdd: Vec<f64> = (0..n).map(|i| error(k, i)).collect();
            fits.push(r.learn(&zdd, 0.0));
            r.last.fill(0.0);
        }
        (r, fits)
    }

    /// The normal equations formed by shifting the last step's equal
    /// those summed afresh over the weighted histories (to round-off:
    /// the same terms in another order), at every step.
    #[test]
    fn shifted_normal_equations_equal_the_direct_sums() {
        let n = 5;
        let error =
            |k: usize, i: usize| ((k * 7 + i * 3) % 11) as f64 - 4.7 + 0.01 * (k * k) as f64;
        let steps = 40;
        for upto in 1..steps {
            let (r, _) = feed(n, upto, error);
            // Direct: A = Σₛ f^(n−s) hₛhₛᵀ, b = Σₛ f^(n−s) eₛhₛ, with hₛ
            // the errors of steps s − 1 … s − 4 (zero before the first).
            let e = |k: isize, i: usize| if k < 0 { 0.0 } else { error(k as usize, i) };
            let (mut a, mut b) = ([[0.0; ORDER]; ORDER], [0.0; ORDER]);
            for s in 0..upto as isize {
                let w = FORGET.powi((upto as isize - 1 - s) as i32);
                for i in 0..n {
                    let h: [f64; ORDER] = std::array::from_fn(|j| e(s - 1 - j as isize, i));
                    for j in 0..ORDER {
                        b[j] += w * e(s, i) * h[j];
                        for k in 0..=j {
                            a[j][k] += w * h[j] * h[k];
                        }
                    }
                }
            }
            let scale = a[0][0].max(1.0);
            for j in 0..ORDER {
                assert!(
                    (r.b[j] - b[j]).abs() <= 1e-12 * scale,
                    "step {upto}: b[{j}]"
                );
                for k in 0..=j {
                    assert!(
                        (r.a[j][k] - a[j][k]).abs() <= 1e-12 * scale,
                        "step {upto}: A[{j}][{k}] {} against {}",
                        r.a[j][k],
                        a[j][k]
                    );
                }
            }
        }
    }

    /// Two decaying modes follow a recurrence of order 4 exactly, with the
    /// coefficients of (x − λ)(x − λ̄)(x − μ)(x − μ̄): the fit finds them,
    /// and the next error it predicts is the true one to 1e-8 of the
    /// errors' size (the ridge of 1e-12 of the trace and round-off).
    #[test]
    fn two_ringing_modes_are_predicted() {
        let n = 6;
        let (mut r, fits) = feed(n, 30, two_modes);
        let c = fits[29];
        // x⁴ − c₁x³ − c₂x² − c₃x − c₄ = Πₘ (x² − 2ρₘ cos Ωₘ x + ρₘ²).
        let (p1, q1) = (2.0 * 0.97 * 1.0f64.cos(), 0.97f64 * 0.97);
        let (p2, q2) = (2.0 * 0.9 * 2.6f64.cos(), 0.9f64 * 0.9);
        let want = [p1 + p2, -(q1 + q2 + p1 * p2), p1 * q2 + p2 * q1, -q1 * q2];
        for j in 0..ORDER {
            assert!(
                (c[j] - want[j]).abs() < 1e-6,
                "c[{j}] {} against {}",
                c[j],
                want[j]
            );
        }
        let (lags, _) = r.lags_and_last();
        for i in 0..n {
            let predicted: f64 = (0..ORDER).map(|j| c[j] * lags[j][i]).sum();
            let size = two_modes(29, i).abs().max(two_modes(28, i).abs());
            assert!(
                (predicted - two_modes(30, i)).abs() < 1e-8 * size.max(0.1),
                "coordinate {i}: {predicted} against {}",
                two_modes(30, i)
            );
        }
    }

    /// No history (a start) or none that varies leaves the plain
    /// extrapolation; a non-finite error too.
    #[test]
    fn a_singular_or_non_finite_fit_adds_nothing() {
        let (_, fits) = feed(4, 3, |_, _| 0.0);
        assert!(fits.iter().all(|c| *c == [0.0; ORDER]));
        let (_, fits) = feed(4, 6, |k, _| if k == 3 { f64::NAN } else { 1.0 + k as f64 });
        assert!(fits[3..].iter().all(|c| *c == [0.0; ORDER]), "{:?}", fits);
    }
}
