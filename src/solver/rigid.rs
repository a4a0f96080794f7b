//! Classical 4th-order Runge-Kutta for the rigid one-DOF motion.
//!
//! The state (φ, φ̇) obeys φ̇′ = φ̈(φ, φ̇) from Lagrange's equation
//! (see [`crate::mechanism`]). RK4's local error is O(Δt⁵), so with the
//! solver's Δt = 10⁻⁵ s the rigid motion is exact to round-off on the scale
//! of the elastic integration's O(Δt²) error.

/// One RK4 step of φ̈ = `acc(φ, φ̇)` from (φ, φ̇) over `dt`, given the
/// first stage's slope `k1w = acc(φ, φ̇)` (the caller usually has it from
/// the previous step's end state, which saves one evaluation).
pub fn rk4_step(
    phi: f64,
    omega: f64,
    k1w: f64,
    dt: f64,
    acc: impl Fn(f64, f64) -> f64,
) -> (f64, f64) {
    let h = 0.5 * dt;
    let k1p = omega;
    let k2p = omega + h * k1w;
    let k2w = acc(phi + h * k1p, k2p);
    let k3p = omega + h * k2w;
    let k3w = acc(phi + h * k2p, k3p);
    let k4p = omega + dt * k3w;
    let k4w = acc(phi + dt * k3p, k4p);
    let s = dt / 6.0;
    (
        phi + s * (k1p + 2.0 * k2p + 2.0 * k3p + k4p),
        omega + s * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The pendulum-like φ̈ = −sin φ against its conserved energy, and the
    /// 4th-order rate: halving Δt divides the energy error by 16. From
    /// 800 steps of 10 s on, the ratio is within 14..20 (it tends to 16 from above).
    #[test]
    fn fourth_order_on_a_nonlinear_oscillator() {
        let energy = |p: f64, w: f64| 0.5 * w * w - p.cos();
        let e0 = energy(2.0, 0.0);
        let mut errs = Vec::new();
        for n in [800usize, 1600, 3200] {
            let dt = 10.0 / n as f64;
            let (mut p, mut w) = (2.0, 0.0);
            for _ in 0..n {
                (p, w) = rk4_step(p, w, -p.sin(), dt, |p, _| -p.sin());
            }
            errs.push((energy(p, w) - e0).abs());
        }
        for e in errs.windows(2) {
            let r = e[0] / e[1];
            assert!((14.0..=20.0).contains(&r), "ratio {r} {errs:?}");
        }
    }
}
