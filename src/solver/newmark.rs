//! Newmark time integration of M(t) ẍ + C(t) ẋ + K(t) x = f(t), with
//! generalized-α's numerical damping as an option.
//!
//! With Rayleigh damping C = α_R M + β_R K (eq. 7 is α_R = 0) and the
//! Newmark parameters γ, β, one step from tₙ to tₙ₊₁ = tₙ + Δt is
//!
//! ```text
//! x̃ = xₙ + Δt vₙ + (½ − β) Δt² aₙ            (predictors)
//! ṽ = vₙ + (1 − γ) Δt aₙ
//! [(1 + γΔt α_R) M + (γΔt β_R + βΔt²) K] aₙ₊₁ = f − α_R M ṽ − K (β_R ṽ + x̃)
//! xₙ₊₁ = x̃ + β Δt² aₙ₊₁,   vₙ₊₁ = ṽ + γ Δt aₙ₊₁
//! ```
//!
//! with M, K and f evaluated at tₙ₊₁. The average-acceleration rule
//! (γ = ½, β = ¼) is the trapezoidal rule on the first-order form: second
//! order accurate, unconditionally stable, and free of numerical damping,
//! so the stiff axial modes (tens of kHz, ωΔt ≫ 1 on refined meshes) stay
//! bounded and the physical damping is Rayleigh's alone.
//! The effective matrix is symmetric positive definite and banded; it is
//! factorised every step because M and K follow the configuration.
//!
//! **Generalized-α** (Chung and Hulbert 1993, in the Newmark form of
//! Arnold and Brüls 2007, as Exudyn's solver has it). Equilibrium holds
//! at tₙ₊₁ with the true acceleration ẍₙ₊₁, and the Newmark update above
//! runs on an algorithmic acceleration a instead:
//!
//! ```text
//! (1 − α_m) aₙ₊₁ + α_m aₙ = (1 − α_f) ẍₙ₊₁ + α_f ẍₙ,   a₀ = ẍ₀
//! α_m = (2ρ∞ − 1)/(ρ∞ + 1),  α_f = ρ∞/(ρ∞ + 1),  γ = ½ + α_f − α_m,  β = ¼(γ + ½)²
//! ```
//!
//! So xₙ₊₁ = x̂ + β′Δt² ẍₙ₊₁ and vₙ₊₁ = v̂ + γ′Δt ẍₙ₊₁, with β′ = βr,
//! γ′ = γr, r = (1 − α_f)/(1 − α_m), and x̂, v̂ the predictors plus
//! βΔt² and γΔt times (α_f ẍₙ − α_m aₙ)/(1 − α_m): the same solve with
//! β′, γ′ in the matrix. Second order for every ρ∞ in [0, 1]; the
//! amplification's spectral radius tends to ρ∞ as ωΔt → ∞ and to 1 as
//! ωΔt → 0. At ρ∞ = 1 (α_m = α_f = ½) a stays ẍ and the rule is the
//! average-acceleration one, computed as above, bit for bit.

use nalgebra::Matrix3;

use crate::fem::band::{NotPositiveDefinite, SymBand};
use crate::fem::system::{LinearSystem, Rayleigh};

/// Newmark parameters, and generalized-α's weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Newmark {
    /// γ.
    pub gamma: f64,
    /// β.
    pub beta: f64,
    /// α_m, the algorithmic acceleration's weight of the old step.
    pub alpha_m: f64,
    /// α_f, the true acceleration's weight of the old step.
    pub alpha_f: f64,
}

impl Newmark {
    /// The average-acceleration (trapezoidal) rule, γ = ½, β = ¼.
    pub const AVERAGE_ACCELERATION: Newmark = Newmark {
        gamma: 0.5,
        beta: 0.25,
        alpha_m: 0.5,
        alpha_f: 0.5,
    };

    /// Generalized-α of spectral radius `rho_inf` at infinite frequency
    /// (0 to 1, clamped): second order, with the least low-frequency
    /// damping for that high-frequency damping. 1 is
    /// [`Newmark::AVERAGE_ACCELERATION`] exactly.
    pub fn generalized_alpha(rho_inf: f64) -> Self {
        let rho = if rho_inf.is_nan() {
            1.0
        } else {
            rho_inf.clamp(0.0, 1.0)
        };
        if rho == 1.0 {
            return Self::AVERAGE_ACCELERATION;
        }
        let alpha_m = (2.0 * rho - 1.0) / (rho + 1.0);
        let alpha_f = rho / (rho + 1.0);
        let gamma = 0.5 + alpha_f - alpha_m;
        Newmark {
            gamma,
            beta: 0.25 * (gamma + 0.5) * (gamma + 0.5),
            alpha_m,
            alpha_f,
        }
    }

    /// Whether the algorithmic acceleration is the true one (α_m = α_f):
    /// plain Newmark.
    pub fn is_plain(&self) -> bool {
        self.alpha_m == self.alpha_f
    }

    /// r = (1 − α_f)/(1 − α_m): ∂aₙ₊₁/∂ẍₙ₊₁.
    pub fn ratio(&self) -> f64 {
        if self.is_plain() {
            1.0
        } else {
            (1.0 - self.alpha_f) / (1.0 - self.alpha_m)
        }
    }

    /// (β′Δt², γ′Δt): ∂xₙ₊₁/∂ẍₙ₊₁ and ∂vₙ₊₁/∂ẍₙ₊₁ at step `dt`.
    pub fn gains(&self, dt: f64) -> (f64, f64) {
        let r = self.ratio();
        (self.beta * dt * dt * r, self.gamma * dt * r)
    }

    /// The old step's share of aₙ₊₁, (α_f ẍₙ − α_m aₙ)/(1 − α_m), for one
    /// coordinate (0 where plain).
    pub fn carried(&self, acc: f64, alg: f64) -> f64 {
        (self.alpha_f * acc - self.alpha_m * alg) / (1.0 - self.alpha_m)
    }

    /// aₙ₊₁ from the new true acceleration `acc_new`, the old one `acc`
    /// and the old algorithmic one `alg`.
    pub fn algorithmic(&self, acc_new: f64, acc: f64, alg: f64) -> f64 {
        self.ratio() * acc_new + self.carried(acc, alg)
    }

    /// The one-step map of an undamped mode of ωΔt = `wh` (unit mass),
    /// on (x, v Δt, a Δt²): equilibrium at tₙ₊₁ weighted by α_f, the
    /// Newmark update on the algorithmic acceleration, its definition.
    pub fn recurrence(&self, wh: f64) -> Matrix3<f64> {
        let w2 = wh * wh;
        let (g, b, am, af) = (self.gamma, self.beta, self.alpha_m, self.alpha_f);
        let a1 = Matrix3::new(1.0, 0.0, -b, 0.0, 1.0, -g, w2 * (1.0 - af), 0.0, 1.0 - am);
        let a0 = Matrix3::new(1.0, 1.0, 0.5 - b, 0.0, 1.0, 1.0 - g, -w2 * af, 0.0, -am);
        a1.try_inverse().unwrap_or_else(Matrix3::zeros) * a0
    }

    /// The rule's relative period error, T_Δt/T − 1, for an undamped mode
    /// of ωΔt = `wh` (0 < wh < π): from the argument of the map's
    /// oscillating eigenvalue pair, ω_Δt Δt = arg λ. The trapezoidal
    /// rule's is wh / (2 atan(wh/2)) − 1 ≈ wh²/12. NaN where no pair
    /// oscillates.
    pub fn period_elongation(&self, wh: f64) -> f64 {
        let arg = self
            .recurrence(wh)
            .complex_eigenvalues()
            .iter()
            .filter(|z| z.im > 0.0)
            .map(|z| z.im.atan2(z.re))
            .fold(f64::NAN, f64::max);
        wh / arg - 1.0
    }

    /// The predictors of a step of `dt`.
    pub fn predictor(&self, dt: f64) -> Predictor {
        Predictor {
            scheme: *self,
            dt,
            cx: (0.5 - self.beta) * dt * dt,
            cv: (1.0 - self.gamma) * dt,
            bo: self.beta * dt * dt,
            go: self.gamma * dt,
        }
    }

    /// After a committed step, each algorithmic acceleration `alg` from
    /// the old true ones `acc` and the new `acc_new` (nothing where plain:
    /// the algorithmic accelerations are then the true ones).
    pub fn advance_algorithmic(&self, alg: &mut [f64], acc: &[f64], acc_new: &[f64]) {
        if self.is_plain() {
            return;
        }
        for ((g, &a), &an) in alg.iter_mut().zip(acc).zip(acc_new) {
            *g = self.algorithmic(an, a, *g);
        }
    }
}

/// A step's predictors (module documentation): x̃ = xₙ + Δt vₙ + (½ −
/// β)Δt² aₙ and ṽ = vₙ + (1 − γ)Δt aₙ, from the true accelerations where
/// plain; from the algorithmic ones plus βΔt² and γΔt times the old
/// step's share of the new one (x̂, v̂) for generalized-α.
#[derive(Debug, Clone, Copy)]
pub struct Predictor {
    scheme: Newmark,
    dt: f64,
    cx: f64,
    cv: f64,
    bo: f64,
    go: f64,
}

impl Predictor {
    /// (x̃, ṽ) of one coordinate from its x, v, true acceleration `acc`
    /// and algorithmic acceleration `alg` (unused where plain).
    #[inline]
    pub fn at(&self, x: f64, v: f64, acc: f64, alg: f64) -> (f64, f64) {
        if self.scheme.is_plain() {
            (x + self.dt * v + self.cx * acc, v + self.cv * acc)
        } else {
            let g = self.scheme.carried(acc, alg);
            (
                x + self.dt * v + self.cx * alg + self.bo * g,
                v + self.cv * alg + self.go * g,
            )
        }
    }
}

/// Integrator state (x, v, a) and its workspace.
#[derive(Debug, Clone)]
pub struct NewmarkIntegrator {
    scheme: Newmark,
    damping: Rayleigh,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    xn: Vec<f64>,
    vn: Vec<f64>,
    an: Vec<f64>,
    /// Generalized-α's algorithmic acceleration (unused where plain).
    alg: Vec<f64>,
    s: SymBand,
}

impl NewmarkIntegrator {
    /// An integrator for `n` DOFs with band matrices of half bandwidth `b`,
    /// at rest (x = v = a = 0).
    pub fn new(n: usize, b: usize, scheme: Newmark, damping: Rayleigh) -> Self {
        NewmarkIntegrator {
            scheme,
            damping,
            x: vec![0.0; n],
            v: vec![0.0; n],
            a: vec![0.0; n],
            xn: vec![0.0; n],
            vn: vec![0.0; n],
            an: vec![0.0; n],
            alg: vec![0.0; n],
            s: SymBand::new(n, b),
        }
    }

    /// Displacements.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Velocities.
    pub fn v(&self) -> &[f64] {
        &self.v
    }

    /// Accelerations.
    pub fn a(&self) -> &[f64] {
        &self.a
    }

    /// Generalized-α's algorithmic accelerations (the accelerations where
    /// plain).
    pub fn algorithmic(&self) -> &[f64] {
        if self.scheme.is_plain() {
            &self.a
        } else {
            &self.alg
        }
    }

    /// The damping.
    pub fn damping(&self) -> Rayleigh {
        self.damping
    }

    /// Sets x and v and the consistent initial acceleration,
    /// M a = f − C v − K x.
    ///
    /// # Errors
    /// If M is not positive definite.
    pub fn start(
        &mut self,
        sys: &impl LinearSystem,
        x0: &[f64],
        v0: &[f64],
    ) -> Result<(), NotPositiveDefinite> {
        self.x.copy_from_slice(x0);
        self.v.copy_from_slice(v0);
        sys.residual(&self.x, &self.v, self.damping, &mut self.an);
        sys.effective_matrix(1.0, 0.0, &mut self.s);
        self.s.factorize()?;
        self.s.solve_in_place(&mut self.an);
        self.a.copy_from_slice(&self.an);
        self.alg.copy_from_slice(&self.an);
        Ok(())
    }

    /// Advances one step with the system (M, K, f) at the new time. On
    /// success the new state is committed; on failure the old one is kept.
    ///
    /// # Errors
    /// [`StepFailure::NotPositiveDefinite`] if the effective matrix cannot be
    /// factorised, [`StepFailure::NonFinite`] if the new state has a NaN or
    /// infinite entry (index of the first one).
    pub fn step(&mut self, dt: f64, sys: &impl LinearSystem) -> Result<(), StepFailure> {
        let Rayleigh {
            alpha: ar,
            beta: br,
        } = self.damping;
        // Predictors x̃, ṽ into xn, vn (generalized-α: x̂, v̂).
        let p = self.scheme.predictor(dt);
        for (i, (xn, vn)) in self.xn.iter_mut().zip(&mut self.vn).enumerate() {
            (*xn, *vn) = p.at(self.x[i], self.v[i], self.a[i], self.alg[i]);
        }
        // The gains of ẍₙ₊₁ in xₙ₊₁ and vₙ₊₁: βΔt², γΔt where plain.
        let (bx, gv) = self.scheme.gains(dt);
        // rhs = f − α M ṽ − K (β ṽ + x̃), built in an.
        sys.residual(&self.xn, &self.vn, self.damping, &mut self.an);
        sys.effective_matrix(1.0 + gv * ar, gv * br + bx, &mut self.s);
        self.s
            .factorize()
            .map_err(StepFailure::NotPositiveDefinite)?;
        self.s.solve_in_place(&mut self.an);
        let mut finite = true;
        for ((xn, vn), &an) in self.xn.iter_mut().zip(&mut self.vn).zip(&self.an) {
            *xn += bx * an;
            *vn += gv * an;
            finite &= xn.is_finite() & vn.is_finite() & an.is_finite();
        }
        if !finite {
            let index = (0..self.x.len())
                .find(|&i| {
                    !(self.xn[i].is_finite() && self.vn[i].is_finite() && self.an[i].is_finite())
                })
                .unwrap_or(0);
            return Err(StepFailure::NonFinite { index });
        }
        self.scheme
            .advance_algorithmic(&mut self.alg, &self.a, &self.an);
        std::mem::swap(&mut self.x, &mut self.xn);
        std::mem::swap(&mut self.v, &mut self.vn);
        std::mem::swap(&mut self.a, &mut self.an);
        Ok(())
    }
}

/// Why a Newmark step failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepFailure {
    /// The effective matrix is not positive definite.
    #[error(transparent)]
    NotPositiveDefinite(NotPositiveDefinite),
    /// The new state has a non-finite entry.
    #[error("elastic state became non-finite at DOF {index}")]
    NonFinite {
        /// First offending DOF.
        index: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::system::BandSystem;

    fn sys<'a>(m: &'a SymBand, k: &'a SymBand, f: &'a [f64]) -> BandSystem<'a> {
        BandSystem { m, k, f }
    }

    fn one_dof(v: f64) -> SymBand {
        let mut a = SymBand::new(1, 0);
        a.add(0, 0, v);
        a
    }

    /// Damped oscillator m ẍ + c ẋ + k x = F sin Ωt from rest, against its
    /// closed-form solution (steady state plus the homogeneous part that
    /// matches x(0) = ẋ(0) = 0). The error must fall as Δt²: the ratio of
    /// errors for Δt and Δt/2 is 4 within 10 %, for Newmark and for
    /// generalized-α at ρ∞ = 0.8, 0.5 and 0.
    #[test]
    fn damped_oscillator_converges_at_second_order() {
        for rho in [1.0, 0.8, 0.5, 0.0] {
            damped_oscillator_at(Newmark::generalized_alpha(rho));
        }
    }

    fn damped_oscillator_at(scheme: Newmark) {
        let (m, k) = (2.0, 800.0);
        let damping = Rayleigh {
            alpha: 0.5,
            beta: 1e-3,
        };
        let c = damping.alpha * m + damping.beta * k;
        let (f0, big_w) = (3.0, 7.0);
        let wn = (k / m).sqrt();
        let zeta = c / (2.0 * (k * m).sqrt());
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        // Steady state X sin(Ωt − δ).
        let den = ((k - m * big_w * big_w).powi(2) + (c * big_w).powi(2)).sqrt();
        let amp = f0 / den;
        let delta = (c * big_w).atan2(k - m * big_w * big_w);
        let xp = |t: f64| amp * (big_w * t - delta).sin();
        let vp0 = amp * big_w * (-delta).cos();
        let xp0 = xp(0.0);
        // Homogeneous e^{−ζωₙt}(A cos ω_d t + B sin ω_d t) with x(0) = −xp0, v(0) = −vp0.
        let ca = -xp0;
        let cb = (-vp0 + zeta * wn * ca) / wd;
        let exact =
            |t: f64| xp(t) + (-zeta * wn * t).exp() * (ca * (wd * t).cos() + cb * (wd * t).sin());
        let t_end = 1.0;
        let mut errors = Vec::new();
        for steps in [500usize, 1000, 2000, 4000] {
            let dt = t_end / steps as f64;
            let (mm, kk) = (one_dof(m), one_dof(k));
            let mut it = NewmarkIntegrator::new(1, 0, scheme, damping);
            it.start(&sys(&mm, &kk, &[0.0]), &[0.0], &[0.0]).unwrap();
            let mut err: f64 = 0.0;
            for n in 1..=steps {
                let t = n as f64 * dt;
                it.step(dt, &sys(&mm, &kk, &[f0 * (big_w * t).sin()]))
                    .unwrap();
                err = err.max((it.x()[0] - exact(t)).abs());
            }
            errors.push(err);
        }
        for w in errors.windows(2) {
            let ratio = w[0] / w[1];
            assert!(
                (3.6..=4.4).contains(&ratio),
                "{scheme:?}: ratio {ratio}, errors {errors:?}"
            );
        }
        // Absolute size: trapezoidal phase error ≈ (ωΔt)²/12 per radian;
        // generalized-α's error constant is larger (its period error grows
        // as ρ∞ falls), within 4 times here.
        let bound = if scheme.is_plain() { 1e-3 } else { 4e-3 };
        assert!(
            errors[3] < bound * amp.max(xp0.abs()) + 1e-6,
            "{scheme:?}: {errors:?}"
        );
    }

    /// Chung and Hulbert's weights: ρ∞ = 1 is the average-acceleration
    /// rule exactly; below, γ = ½ + α_f − α_m (second order) and β = ¼(γ
    /// + ½)², e.g. ρ∞ = 0.8: α_m = 1/3, α_f = 4/9.
    #[test]
    fn generalized_alpha_weights() {
        assert_eq!(
            Newmark::generalized_alpha(1.0),
            Newmark::AVERAGE_ACCELERATION
        );
        assert!(Newmark::AVERAGE_ACCELERATION.is_plain());
        let g = Newmark::generalized_alpha(0.8);
        assert!(!g.is_plain());
        assert!((g.alpha_m - 1.0 / 3.0).abs() < 1e-15);
        assert!((g.alpha_f - 4.0 / 9.0).abs() < 1e-15);
        assert!((g.gamma - (0.5 + 4.0 / 9.0 - 1.0 / 3.0)).abs() < 1e-15);
        assert!((g.beta - 0.25 * (g.gamma + 0.5).powi(2)).abs() < 1e-15);
        let z = Newmark::generalized_alpha(0.0);
        assert_eq!(
            (z.alpha_m, z.alpha_f, z.gamma, z.beta),
            (-1.0, 0.0, 1.5, 1.0)
        );
    }

    /// The step's amplification for ẍ = −ω²x against the textbook
    /// recurrence. The integrator's map of (x, v, a) over a step, taken
    /// from three steps of its own (a linear map: S₁ S₀⁻¹), equals
    /// A = A₁⁻¹A₀ of the recurrence written out (equilibrium at tₙ₊₁, the
    /// Newmark update on the algorithmic acceleration, its definition) to
    /// 1e-9, at ωΔt from 0.1 to 1000. The recurrence's spectral radius
    /// then is ρ∞ as ωΔt → ∞ (at 10⁹, within 2e-3: the limit's triple
    /// root splits as (ωΔt)^(−1/3)) and 1 − O((ωΔt)⁴) as ωΔt → 0 (at
    /// 0.01, within 1e-7 of 1): the low modes kept, the high ones damped
    /// by ρ∞ a step.
    #[test]
    fn high_frequencies_decay_by_the_spectral_radius() {
        // Units with Δt = 1: ω = ωΔt.
        let radius = |a: &Matrix3<f64>| {
            a.complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max)
        };
        let damping = Rayleigh {
            alpha: 0.0,
            beta: 0.0,
        };
        for rho in [0.0, 0.5, 0.8] {
            let sc = Newmark::generalized_alpha(rho);
            for wh in [0.1, 1.0, 10.0, 1000.0] {
                let (m, k) = (one_dof(1.0), one_dof(wh * wh));
                let mut it = NewmarkIntegrator::new(1, 0, sc, damping);
                it.start(&sys(&m, &k, &[0.0]), &[1.0], &[0.3]).unwrap();
                let mut cols = Vec::new();
                for _ in 0..4 {
                    cols.push([it.x()[0], it.v()[0], it.algorithmic()[0]]);
                    it.step(1.0, &sys(&m, &k, &[0.0])).unwrap();
                }
                let mat = |c: &[[f64; 3]]| Matrix3::from_fn(|i, j| c[j][i]);
                let measured = mat(&cols[1..4]) * mat(&cols[0..3]).try_inverse().unwrap();
                let expected = sc.recurrence(wh);
                let scale = expected.abs().max();
                assert!(
                    (measured - expected).abs().max() <= 1e-9 * scale,
                    "ρ∞ {rho}, ωΔt {wh}: {measured} against {expected}"
                );
            }
            let far = radius(&sc.recurrence(1e9));
            assert!(
                (far - rho).abs() < 2e-3,
                "ρ∞ {rho}: radius {far} at ωΔt 1e9"
            );
            let near = radius(&sc.recurrence(0.01));
            assert!(
                (1.0 - near).abs() < 1e-7,
                "ρ∞ {rho}: radius {near} at ωΔt 0.01"
            );
        }
        // Newmark: radius 1 at every frequency (at 1e9 the eigenvalues of
        // the ill-conditioned recurrence lose 1e-5 to rounding).
        for wh in [0.01, 1.0, 1000.0] {
            let plain = radius(&Newmark::AVERAGE_ACCELERATION.recurrence(wh));
            assert!((plain - 1.0).abs() < 1e-9, "ωΔt {wh}: {plain}");
        }
    }

    /// The period error against an independent count: a one-DOF mode
    /// at ωΔt = 0.5 stepped 4000 times, its period from the first and
    /// last upward zero crossings (interpolated linearly: a sine's
    /// curvature vanishes at its crossings, so each errs by ~(ωΔt)³/24 of
    /// a step, ~10⁻⁶ of the period over the ~300 periods, against errors
    /// of 2–4·10⁻² here). The trapezoidal rule's closed form,
    /// wh / (2 atan(wh/2)) − 1, to 1e-12; the stepped count of it and of
    /// generalized-α at ρ∞ = 0.8 and 0.5 to 1e-4 of the error.
    #[test]
    fn the_period_error_is_what_a_stepped_mode_shows() {
        for wh in [0.1, 0.5, 1.0] {
            let plain = Newmark::AVERAGE_ACCELERATION.period_elongation(wh);
            let closed = wh / (2.0 * (wh / 2.0).atan()) - 1.0;
            assert!(
                (plain - closed).abs() < 1e-12,
                "ωΔt {wh}: {plain} against {closed}"
            );
        }
        let damping = Rayleigh {
            alpha: 0.0,
            beta: 0.0,
        };
        for rho in [1.0, 0.8, 0.5] {
            let sc = Newmark::generalized_alpha(rho);
            let wh: f64 = 0.5;
            let (m, k) = (one_dof(1.0), one_dof(wh * wh));
            let mut it = NewmarkIntegrator::new(1, 0, sc, damping);
            it.start(&sys(&m, &k, &[0.0]), &[0.0], &[1.0]).unwrap();
            let mut crossings = Vec::new();
            let mut last = it.x()[0];
            for n in 0..4000 {
                it.step(1.0, &sys(&m, &k, &[0.0])).unwrap();
                let x = it.x()[0];
                if last < 0.0 && x >= 0.0 {
                    crossings.push(f64::from(n) + last / (last - x));
                }
                last = x;
            }
            let periods = (crossings.len() - 1) as f64;
            let measured = (crossings[crossings.len() - 1] - crossings[0]) / periods;
            let counted = measured * wh / std::f64::consts::TAU - 1.0;
            let predicted = sc.period_elongation(wh);
            assert!(
                (counted - predicted).abs() < 1e-4 * predicted,
                "ρ∞ {rho}: counted {counted}, predicted {predicted}"
            );
        }
    }

    /// Energy bookkeeping for a two-DOF damped system driven by a force and
    /// then released: the work of the force equals the kinetic plus strain
    /// energy plus what damping dissipated, ∫ vᵀ C v dt. The integrals are
    /// taken by Simpson's rule over the computed samples; the bookkeeping
    /// error is then O(Δt²) (the scheme's own), 1e-4 of the input here.
    #[test]
    fn energy_balance_with_damping() {
        let mut m = SymBand::new(2, 1);
        m.add(0, 0, 1.0);
        m.add(1, 1, 0.5);
        m.add(1, 0, 0.1);
        let mut k = SymBand::new(2, 1);
        k.add(0, 0, 400.0);
        k.add(1, 1, 300.0);
        k.add(1, 0, -150.0);
        let damping = Rayleigh {
            alpha: 0.3,
            beta: 2e-3,
        };
        let dt = 1e-4;
        let steps = 40_000; // 4 s; force on for the first second
        let force = |t: f64| {
            if t < 1.0 {
                [2.0 * (9.0 * t).sin(), -1.0 + (3.0 * t).cos()]
            } else {
                [0.0, 0.0]
            }
        };
        let mut it = NewmarkIntegrator::new(2, 1, Newmark::AVERAGE_ACCELERATION, damping);
        it.start(&sys(&m, &k, &force(0.0)), &[0.0, 0.0], &[0.0, 0.0])
            .unwrap();
        let mut power_in = vec![0.0];
        let mut power_diss = vec![0.0];
        let mut tmp = [0.0; 2];
        let mut tmp2 = [0.0; 2];
        for n in 1..=steps {
            let t = n as f64 * dt;
            let f = force(t);
            it.step(dt, &sys(&m, &k, &f)).unwrap();
            let v = it.v();
            power_in.push(f[0] * v[0] + f[1] * v[1]);
            m.mul_vec(v, &mut tmp);
            k.mul_vec(v, &mut tmp2);
            let cv = [
                damping.alpha * tmp[0] + damping.beta * tmp2[0],
                damping.alpha * tmp[1] + damping.beta * tmp2[1],
            ];
            power_diss.push(v[0] * cv[0] + v[1] * cv[1]);
        }
        let simpson = |p: &[f64]| -> f64 {
            let n = p.len() - 1;
            let mut s = p[0] + p[n];
            for (i, v) in p.iter().enumerate().take(n).skip(1) {
                s += if i % 2 == 1 { 4.0 } else { 2.0 } * v;
            }
            s * dt / 3.0
        };
        // The force jumps to zero at t = 1: integrate the two pieces apart.
        let cut = 10_000;
        let w_in = simpson(&power_in[..=cut]) + simpson(&power_in[cut..]);
        let dissipated = simpson(&power_diss[..=cut]) + simpson(&power_diss[cut..]);
        let (x, v) = (it.x(), it.v());
        m.mul_vec(v, &mut tmp);
        k.mul_vec(x, &mut tmp2);
        let stored =
            0.5 * (v[0] * tmp[0] + v[1] * tmp[1]) + 0.5 * (x[0] * tmp2[0] + x[1] * tmp2[1]);
        assert!(w_in > 0.0);
        assert!(
            dissipated > 0.5 * w_in,
            "most energy should be dissipated by t = 4 s"
        );
        let residual = (w_in - stored - dissipated).abs();
        assert!(
            residual < 1e-4 * w_in,
            "in {w_in}, stored {stored}, dissipated {dissipated}"
        );
    }

    /// Undamped free vibration of stiff modes with ωΔt = 50 stays bounded
    /// (unconditional stability): the energy is conserved to round-off.
    #[test]
    fn stiff_undamped_mode_is_stable() {
        let (m, k) = (one_dof(1.0), one_dof(2.5e9)); // ω = 5e4 rad/s
        let damping = Rayleigh {
            alpha: 0.0,
            beta: 0.0,
        };
        let mut it = NewmarkIntegrator::new(1, 0, Newmark::AVERAGE_ACCELERATION, damping);
        it.start(&sys(&m, &k, &[0.0]), &[1e-3], &[0.0]).unwrap();
        let e0 = 0.5 * 2.5e9 * 1e-6;
        for _ in 0..10_000 {
            it.step(1e-3, &sys(&m, &k, &[0.0])).unwrap();
        }
        let e = 0.5 * it.v()[0].powi(2) + 0.5 * 2.5e9 * it.x()[0].powi(2);
        assert!((e - e0).abs() < 1e-9 * e0);
    }
}
