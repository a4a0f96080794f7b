//! Kinematics and rigid-body dynamics of the slider-crank.
//!
//! Crank O–A of length r turns about the origin O by the angle φ
//! (counter-clockwise, φ = 0 puts A on +x). The rod A–B of length l makes
//! the angle ψ with +x; the slider B moves on the line y = e (e = 0: the x
//! axis). Loop closure A + l e(ψ) = B with B_y = e gives
//!
//! ```text
//! sin ψ = (e − r sin φ) / l,          cos ψ = +√(1 − sin²ψ)   (B right of A)
//! ψ′  = −r cos φ / (l cos ψ)
//! ψ″  = (r sin φ + l sin ψ ψ′²) / (l cos ψ)
//! x_B = r cos φ + l cos ψ
//! x_B′ = −r sin φ − l sin ψ ψ′,       x_B″ = −r cos φ − l cos ψ ψ′² − l sin ψ ψ″
//! ```
//!
//! (′ = d/dφ). With r + |e| < l the crank turns fully and cos ψ > 0.
//!
//! The rigid mechanism has one DOF. Its kinetic energy T = ½ J(φ) φ̇² holds
//! the crank as a uniform bar about O, the rod as a uniform bar (mass m_r at
//! its centre G, J_G = m_r l²/12) and the slider as a point mass m_s:
//!
//! ```text
//! J(φ)  = ρ_c A_c r³/3 + m_r |G′|² + J_G ψ′² + m_s x_B′²
//! ½J′(φ) = m_r G′·G″ + J_G ψ′ψ″ + m_s x_B′ x_B″
//! ```
//!
//! and Lagrange's equation is J(φ) φ̈ + ½ J′(φ) φ̇² = M_t.
//! The torque law of the paper (eq. 13) is M_t = M_t0 + M_t1 sin φ.

/// What the mechanism drives: viscous friction at the crank bearing and
/// at the slider guide, and a constant force on the slider along +x.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Load {
    /// Bearing friction coefficient, N·m·s/rad.
    pub crank_viscous: f64,
    /// Guide friction coefficient, N·s/m.
    pub slider_viscous: f64,
    /// Force on the slider, N.
    pub slider_force: f64,
}

impl Load {
    /// The force on the slider along x at slider speed ẋ_B, N.
    pub fn slider(&self, xb_dot: f64) -> f64 {
        self.slider_force - self.slider_viscous * xb_dot
    }
}

/// Dimensions and inertia of the rigid mechanism.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mechanism {
    /// Crank length r, m.
    pub r: f64,
    /// Rod length l, m.
    pub l: f64,
    /// Slider offset e: the slider moves on y = e, m.
    pub e: f64,
    /// Crank mass per length ρ_c A_c, kg/m.
    pub crank_line_mass: f64,
    /// Rod mass per length ρ_r A_r, kg/m.
    pub rod_line_mass: f64,
    /// Slider mass m_s, kg.
    pub slider_mass: f64,
}

/// How far from a pose's angle [`Mechanism::pose_near`] uses its series,
/// rad (a step at 5000 rad/s and Δt = 10⁻⁵ s turns the crank 0.05 rad).
pub const NEAR: f64 = 0.05;

/// sin φ and cos φ from those of a nearby φ₀: by the angle-addition
/// formulas with δ = φ − φ₀'s by their Taylor series, whose truncation
/// is below half an ulp for |δ| ≤ [`NEAR`] (the first term left out,
/// δ⁹/9!, is < 10⁻¹⁷), so the result is the exact one to round-off (an
/// ulp or two); farther away, from libm. A chain of these from one result
/// to the next would let the roundings add up: start from libm's.
#[inline]
pub fn sin_cos_near(phi: f64, phi0: f64, sin0: f64, cos0: f64) -> (f64, f64) {
    let d = phi - phi0;
    if d.abs() > NEAR {
        return phi.sin_cos();
    }
    // Products with the rounded reciprocals of the factorials, not
    // divisions, grouped in powers of δ² (Estrin's scheme): every RK4
    // stage waits on this chain, and Horner's would be twice as long.
    let d2 = d * d;
    let d4 = d2 * d2;
    let sd = d * ((1.0 - d2 * (1.0 / 6.0)) + d4 * ((1.0 / 120.0) - d2 * (1.0 / 5040.0)));
    let cd = (1.0 - d2 * 0.5) + d4 * (((1.0 / 24.0) - d2 * (1.0 / 720.0)) + d4 * (1.0 / 40320.0));
    (sin0 * cd + cos0 * sd, cos0 * cd - sin0 * sd)
}

/// The configuration at a crank angle, with the derivatives with respect to φ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Crank angle φ, rad.
    pub phi: f64,
    /// cos φ, sin φ.
    pub cos_phi: f64,
    /// sin φ.
    pub sin_phi: f64,
    /// cos ψ (ψ, the rod angle, is in (−π/2, π/2): see [`Pose::psi`]).
    pub cos_psi: f64,
    /// sin ψ.
    pub sin_psi: f64,
    /// dψ/dφ.
    pub psi1: f64,
    /// d²ψ/dφ².
    pub psi2: f64,
    /// Slider position x_B, m.
    pub xb: f64,
    /// dx_B/dφ, m.
    pub xb1: f64,
    /// d²x_B/dφ², m.
    pub xb2: f64,
}

/// Velocities and accelerations at a state (φ, φ̇, φ̈).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// The configuration.
    pub pose: Pose,
    /// Crank speed φ̇, rad/s.
    pub omega: f64,
    /// Crank acceleration φ̈, rad/s².
    pub alpha: f64,
    /// Rod angular velocity ψ̇, rad/s.
    pub psi_dot: f64,
    /// Rod angular acceleration ψ̈, rad/s².
    pub psi_ddot: f64,
    /// Slider velocity ẋ_B, m/s.
    pub xb_dot: f64,
    /// Slider acceleration ẍ_B, m/s².
    pub xb_ddot: f64,
}

impl Pose {
    /// Rod angle ψ from +x, rad, in (−π/2, π/2). (Computed on demand: the
    /// dynamics need only its sine and cosine.)
    pub fn psi(&self) -> f64 {
        self.sin_psi.atan2(self.cos_psi)
    }
}

impl Mechanism {
    /// Rod mass m_r, kg.
    pub fn rod_mass(&self) -> f64 {
        self.rod_line_mass * self.l
    }

    /// Moment of inertia of the crank about O, kg·m².
    pub fn crank_inertia(&self) -> f64 {
        self.crank_line_mass * self.r.powi(3) / 3.0
    }

    /// The configuration at crank angle `phi`.
    pub fn pose(&self, phi: f64) -> Pose {
        let (sin_phi, cos_phi) = phi.sin_cos();
        self.pose_with(phi, sin_phi, cos_phi)
    }

    /// The configuration at crank angle `phi` near a pose's angle (an RK4
    /// stage within a step of it): sin φ and cos φ by the angle-addition
    /// formulas from the pose's ([`sin_cos_near`]: for |δ| ≤ [`NEAR`], the
    /// exact values to round-off). Farther away, as [`Self::pose`].
    pub fn pose_near(&self, base: &Pose, phi: f64) -> Pose {
        let (sin_phi, cos_phi) = sin_cos_near(phi, base.phi, base.sin_phi, base.cos_phi);
        self.pose_with(phi, sin_phi, cos_phi)
    }

    /// The configuration at crank angle `phi`, given its sine and cosine.
    fn pose_with(&self, phi: f64, sin_phi: f64, cos_phi: f64) -> Pose {
        let (r, l) = (self.r, self.l);
        // 1/l does not depend on φ: its division is off the chain.
        let inv_l = 1.0 / l;
        let sin_psi = (self.e - r * sin_phi) * inv_l;
        let x = 1.0 - sin_psi * sin_psi;
        let cos_psi = x.sqrt();
        let lc = l * cos_psi;
        // The substitutions below multiply by 1/(l cos ψ), taken as
        // cos ψ/(l cos² ψ): its division runs alongside the square root,
        // and ψ′² = (r cos φ)²/(l² cos² ψ) needs no square root at all.
        let inv_lx = inv_l / x;
        let inv_lc = cos_psi * inv_lx;
        let rc = r * cos_phi;
        let psi1 = -rc * inv_lc;
        let psi1_sq = (rc * rc) * (inv_l * inv_lx);
        let psi2 = (r * sin_phi + l * sin_psi * psi1_sq) * inv_lc;
        let xb = rc + lc;
        let xb1 = -r * sin_phi - l * sin_psi * psi1;
        let xb2 = -rc - lc * psi1_sq - l * sin_psi * psi2;
        Pose {
            phi,
            cos_phi,
            sin_phi,
            cos_psi,
            sin_psi,
            psi1,
            psi2,
            xb,
            xb1,
            xb2,
        }
    }

    /// Generalised inertia J(φ) and ½ dJ/dφ at a pose.
    pub fn inertia(&self, p: &Pose) -> (f64, f64) {
        let (r, l) = (self.r, self.l);
        let mr = self.rod_mass();
        let jg = mr * l * l / 12.0;
        let h = 0.5 * l;
        // G′ = A′ + h ψ′ n(ψ),  G″ = A″ + h (ψ″ n(ψ) − ψ′² e(ψ))
        let gx1 = -r * p.sin_phi - h * p.psi1 * p.sin_psi;
        let gy1 = r * p.cos_phi + h * p.psi1 * p.cos_psi;
        let p1sq = p.psi1 * p.psi1;
        let gx2 = -r * p.cos_phi - h * (p.psi2 * p.sin_psi + p1sq * p.cos_psi);
        let gy2 = -r * p.sin_phi + h * (p.psi2 * p.cos_psi - p1sq * p.sin_psi);
        let j = self.crank_inertia()
            + mr * (gx1 * gx1 + gy1 * gy1)
            + jg * p1sq
            + self.slider_mass * p.xb1 * p.xb1;
        let half_dj =
            mr * (gx1 * gx2 + gy1 * gy2) + jg * p.psi1 * p.psi2 + self.slider_mass * p.xb1 * p.xb2;
        (j, half_dj)
    }

    /// The generalized force on φ: the drive torque, the bearing friction
    /// −c φ̇, and the slider's force F through its virtual work F δx_B
    /// (δx_B = x_B′ δφ).
    pub fn generalized_force(&self, p: &Pose, omega: f64, torque: f64, load: &Load) -> f64 {
        torque - load.crank_viscous * omega + load.slider(p.xb1 * omega) * p.xb1
    }

    /// Crank acceleration φ̈ from Lagrange's equation under the generalized
    /// force `torque`.
    pub fn acceleration(&self, p: &Pose, omega: f64, torque: f64) -> f64 {
        let (j, half_dj) = self.inertia(p);
        // J is ready before the numerator (which waits on ψ″): its
        // reciprocal's latency hides behind it.
        let inv_j = 1.0 / j;
        (torque - half_dj * omega * omega) * inv_j
    }

    /// Kinetic energy ½ J(φ) φ̇², J.
    pub fn kinetic_energy(&self, phi: f64, omega: f64) -> f64 {
        0.5 * self.inertia(&self.pose(phi)).0 * omega * omega
    }

    /// Velocities and accelerations of the whole mechanism.
    pub fn motion(&self, pose: Pose, omega: f64, alpha: f64) -> Motion {
        let w2 = omega * omega;
        Motion {
            pose,
            omega,
            alpha,
            psi_dot: pose.psi1 * omega,
            psi_ddot: pose.psi2 * w2 + pose.psi1 * alpha,
            xb_dot: pose.xb1 * omega,
            xb_ddot: pose.xb2 * w2 + pose.xb1 * alpha,
        }
    }

    /// Position of the crank pin A.
    pub fn point_a(&self, p: &Pose) -> [f64; 2] {
        [self.r * p.cos_phi, self.r * p.sin_phi]
    }
}

/// The paper's torque law (eq. 13): M_t = M_t0 + M_t1 sin φ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLaw {
    /// Constant part M_t0, N·m.
    pub mt0: f64,
    /// Amplitude M_t1 of the sin φ part, N·m.
    pub mt1: f64,
}

impl TorqueLaw {
    /// The torque at crank angle φ, given sin φ.
    pub fn at_sin(&self, sin_phi: f64) -> f64 {
        self.mt0 + self.mt1 * sin_phi
    }

    /// Work done by the law from φ₀ to φ₁: M_t0 (φ₁ − φ₀) + M_t1 (cos φ₀ − cos φ₁).
    pub fn work(&self, phi0: f64, phi1: f64) -> f64 {
        self.mt0 * (phi1 - phi0) + self.mt1 * (phi0.cos() - phi1.cos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's mechanism (Table 1, rod at maximal stiffness).
    fn paper() -> Mechanism {
        Mechanism {
            r: 0.1,
            l: 0.4,
            e: 0.0,
            crank_line_mass: 2710.0 * 1.107e-3,
            rod_line_mass: 2710.0 * 1.225e-4,
            slider_mass: 0.2,
        }
    }

    fn offset() -> Mechanism {
        Mechanism { e: 0.05, ..paper() }
    }

    /// Composite Simpson weight of sample i of 0..=n (n even), without h/3.
    fn simpson_weight(i: usize, n: usize) -> f64 {
        if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        }
    }

    fn angles() -> impl Iterator<Item = f64> {
        (0..73).map(|k| -7.0 + 0.2 * k as f64)
    }

    /// `pose_near` against `pose`: every field within a few ulps of the
    /// direct evaluation (sin and cos of the sum by addition, then the same
    /// arithmetic), over every crank angle and steps up to NEAR; past NEAR
    /// it is the direct evaluation itself.
    #[test]
    fn pose_near_is_pose_to_round_off() {
        let close = |a: f64, b: f64, scale: f64| (a - b).abs() <= 4.0 * f64::EPSILON * scale;
        for m in [paper(), offset()] {
            for phi in angles() {
                let base = m.pose(phi);
                for d in [1e-9, -3e-6, 2.5e-4, -0.01, 0.049, NEAR] {
                    let (want, got) = (m.pose(phi + d), m.pose_near(&base, phi + d));
                    assert_eq!(got.phi, want.phi);
                    for (g, w, scale) in [
                        (got.sin_phi, want.sin_phi, 1.0),
                        (got.cos_phi, want.cos_phi, 1.0),
                        (got.sin_psi, want.sin_psi, 1.0),
                        (got.cos_psi, want.cos_psi, 1.0),
                        (got.psi1, want.psi1, 1.0),
                        (got.psi2, want.psi2, 1.0),
                        (got.xb, want.xb, m.l),
                        (got.xb1, want.xb1, m.l),
                        (got.xb2, want.xb2, m.l),
                    ] {
                        assert!(close(g, w, scale), "{phi} + {d}: {g} vs {w}");
                    }
                }
                assert_eq!(m.pose_near(&base, phi + 0.06), m.pose(phi + 0.06));
            }
        }
    }

    /// A + l e(ψ) = B with B on the guide, to round-off (1e-12 m on 0.5 m).
    #[test]
    fn loop_closes() {
        for m in [paper(), offset()] {
            for phi in angles() {
                let p = m.pose(phi);
                let a = m.point_a(&p);
                let bx = a[0] + m.l * p.psi().cos();
                let by = a[1] + m.l * p.psi().sin();
                assert!((bx - p.xb).abs() < 1e-12, "x at {phi}");
                assert!((by - m.e).abs() < 1e-12, "y at {phi}");
                assert!(p.cos_psi > 0.0);
            }
        }
    }

    /// Central differences of order 4 in φ (h = 1e-3: truncation ~h⁴ ≈ 1e-12,
    /// round-off ~1e-16/h ≈ 1e-13) against the analytic derivatives.
    fn d1(f: impl Fn(f64) -> f64, x: f64) -> f64 {
        dh(f, x, 1e-3)
    }

    fn dh(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
        (-f(x + 2.0 * h) + 8.0 * f(x + h) - 8.0 * f(x - h) + f(x - 2.0 * h)) / (12.0 * h)
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for m in [paper(), offset()] {
            for phi in angles() {
                let p = m.pose(phi);
                let tol = 1e-9;
                assert!((d1(|x| m.pose(x).psi(), phi) - p.psi1).abs() < tol);
                assert!((d1(|x| m.pose(x).psi1, phi) - p.psi2).abs() < tol);
                assert!((d1(|x| m.pose(x).xb, phi) - p.xb1).abs() < tol);
                assert!((d1(|x| m.pose(x).xb1, phi) - p.xb2).abs() < tol);
                let (_, half_dj) = m.inertia(&p);
                let dj = d1(|x| m.inertia(&m.pose(x)).0, phi);
                assert!((0.5 * dj - half_dj).abs() < 1e-12, "J′ at {phi}");
            }
        }
    }

    /// Time derivatives along a prescribed motion φ(t) = 0.3 + 2t + 5t²:
    /// ψ̇, ψ̈, ẋ_B, ẍ_B from `motion` against differences in t. With speeds
    /// up to 21 rad/s the fifth time derivative reaches ~1e6, so h = 1e-4 s
    /// (truncation ~1e-16·1e6 = 1e-10, round-off ~1e-16·10/h = 1e-11).
    #[test]
    fn velocities_and_accelerations_match_time_differences() {
        let m = offset();
        let phi = |t: f64| 0.3 + 2.0 * t + 5.0 * t * t;
        for k in 0..20 {
            let t = 0.1 * k as f64;
            let mo = m.motion(m.pose(phi(t)), 2.0 + 10.0 * t, 10.0);
            let h = 1e-4;
            let tol = 1e-8;
            assert!((dh(|s| m.pose(phi(s)).psi(), t, h) - mo.psi_dot).abs() < tol);
            assert!((dh(|s| m.pose(phi(s)).xb, t, h) - mo.xb_dot).abs() < tol);
            let psi_dot = |s: f64| m.motion(m.pose(phi(s)), 2.0 + 10.0 * s, 10.0).psi_dot;
            let xb_dot = |s: f64| m.motion(m.pose(phi(s)), 2.0 + 10.0 * s, 10.0).xb_dot;
            assert!((dh(psi_dot, t, h) - mo.psi_ddot).abs() < tol);
            assert!((dh(xb_dot, t, h) - mo.xb_ddot).abs() < tol);
        }
    }

    /// J(φ) against the kinetic energy summed over the rod by quadrature
    /// (Simpson, 2000 intervals: the integrand is quadratic in s, so exact)
    /// with point velocities from finite differences.
    #[test]
    fn inertia_is_the_kinetic_energy_of_the_parts() {
        let m = offset();
        for phi in angles().step_by(7) {
            let p = m.pose(phi);
            let n = 2000;
            let mut t_rod = 0.0;
            for i in 0..=n {
                let s = m.l * i as f64 / n as f64;
                let w = simpson_weight(i, n);
                // point of the rod at s, velocity per unit φ̇
                let vx = d1(
                    |x| {
                        let q = m.pose(x);
                        m.r * q.cos_phi + s * q.cos_psi
                    },
                    phi,
                );
                let vy = d1(
                    |x| {
                        let q = m.pose(x);
                        m.r * q.sin_phi + s * q.sin_psi
                    },
                    phi,
                );
                t_rod += w * (vx * vx + vy * vy);
            }
            t_rod *= m.l / (3.0 * n as f64) * m.rod_line_mass;
            let expected = m.crank_inertia() + t_rod + m.slider_mass * p.xb1 * p.xb1;
            let (j, _) = m.inertia(&p);
            assert!((j - expected).abs() < 1e-9 * j, "{j} vs {expected}");
        }
    }

    #[test]
    fn torque_law_work_is_its_integral() {
        let law = TorqueLaw { mt0: 0.1, mt1: 0.1 };
        // Simpson on [0.2, 7.0] with 10 000 intervals: error ~1e-16.
        let (a, b, n) = (0.2, 7.0, 10_000);
        let h = (b - a) / n as f64;
        let mut s = 0.0;
        for i in 0..=n {
            let x = a + h * i as f64;
            let w = simpson_weight(i, n);
            s += w * law.at_sin(x.sin());
        }
        s *= h / 3.0;
        assert!((s - law.work(a, b)).abs() < 1e-12);
    }
}
