//! Newmark time integration of M(t) ẍ + C(t) ẋ + K(t) x = f(t).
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

use crate::fem::band::{NotPositiveDefinite, SymBand};
use crate::fem::system::{LinearSystem, Rayleigh};

/// Newmark parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Newmark {
    /// γ.
    pub gamma: f64,
    /// β.
    pub beta: f64,
}

impl Newmark {
    /// The average-acceleration (trapezoidal) rule, γ = ½, β = ¼.
    pub const AVERAGE_ACCELERATION: Newmark = Newmark {
        gamma: 0.5,
        beta: 0.25,
    };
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
        let Newmark { gamma, beta } = self.scheme;
        let Rayleigh {
            alpha: ar,
            beta: br,
        } = self.damping;
        let dt2 = dt * dt;
        // Predictors x̃, ṽ into xn, vn.
        let (cx, cv) = ((0.5 - beta) * dt2, (1.0 - gamma) * dt);
        for ((((xn, vn), &x), &v), &a) in self
            .xn
            .iter_mut()
            .zip(&mut self.vn)
            .zip(&self.x)
            .zip(&self.v)
            .zip(&self.a)
        {
            *xn = x + dt * v + cx * a;
            *vn = v + cv * a;
        }
        // rhs = f − α M ṽ − K (β ṽ + x̃), built in an.
        sys.residual(&self.xn, &self.vn, self.damping, &mut self.an);
        sys.effective_matrix(
            1.0 + gamma * dt * ar,
            gamma * dt * br + beta * dt2,
            &mut self.s,
        );
        self.s
            .factorize()
            .map_err(StepFailure::NotPositiveDefinite)?;
        self.s.solve_in_place(&mut self.an);
        let (bx, gv) = (beta * dt2, gamma * dt);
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
    /// errors for Δt and Δt/2 is 4 within 10 %.
    #[test]
    fn damped_oscillator_converges_at_second_order() {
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
            let mut it = NewmarkIntegrator::new(1, 0, Newmark::AVERAGE_ACCELERATION, damping);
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
                "ratio {ratio}, errors {errors:?}"
            );
        }
        // Absolute size: trapezoidal phase error ≈ (ωΔt)²/12 per radian.
        assert!(errors[3] < 1e-3 * amp.max(xp0.abs()) + 1e-6);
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
