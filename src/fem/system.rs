//! The linear-system seam between the finite elements and the integrators:
//! a second-order system M ẍ + C ẋ + K x = f at one instant, with Rayleigh
//! damping C = α M + β K (the paper's eq. 7 is α = 0).
//!
//! The mesh implements [`LinearSystem`] element by element
//! ([`super::mesh::MeshFrame`]); [`BandSystem`] wraps assembled band
//! matrices; the Newmark integrator (`solver::newmark`, above) consumes
//! either. Both sides import this module, so neither imports the other.

use super::band::SymBand;

/// A linear second-order system M ẍ + C ẋ + K x = f at one instant, as
/// the integrator needs it. Implementations may assemble M and K (see
/// [`BandSystem`]) or work element by element.
pub trait LinearSystem {
    /// Writes S = `cm`·M + `ck`·K into `s` (same shape as the system).
    fn effective_matrix(&self, cm: f64, ck: f64, s: &mut SymBand);
    /// Writes r = f − M (α v) − K (β v + x), with α, β of `damping`.
    fn residual(&self, x: &[f64], v: &[f64], damping: Rayleigh, r: &mut [f64]);
}

/// A system given by assembled band matrices and a load vector.
#[derive(Debug, Clone, Copy)]
pub struct BandSystem<'a> {
    /// Mass matrix.
    pub m: &'a SymBand,
    /// Stiffness matrix.
    pub k: &'a SymBand,
    /// Load vector.
    pub f: &'a [f64],
}

impl LinearSystem for BandSystem<'_> {
    fn effective_matrix(&self, cm: f64, ck: f64, s: &mut SymBand) {
        s.set_combination(cm, self.m, ck, self.k);
    }

    fn residual(&self, x: &[f64], v: &[f64], damping: Rayleigh, r: &mut [f64]) {
        let n = x.len();
        let t: Vec<f64> = (0..n).map(|i| damping.beta * v[i] + x[i]).collect();
        self.k.mul_vec(&t, r);
        let mut mv = vec![0.0; n];
        self.m.mul_vec(v, &mut mv);
        for i in 0..n {
            r[i] = self.f[i] - r[i] - damping.alpha * mv[i];
        }
    }
}

/// Rayleigh damping coefficients: C = α M + β K.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rayleigh {
    /// Mass-proportional coefficient α, 1/s.
    pub alpha: f64,
    /// Stiffness-proportional coefficient β, s (paper: 9.03·10⁻⁷ s).
    pub beta: f64,
}

impl Rayleigh {
    /// The damping ratio this damping gives a mode of angular frequency ω:
    /// ζ = α / (2ω) + β ω / 2.
    pub fn damping_ratio(&self, omega: f64) -> f64 {
        self.alpha / (2.0 * omega) + self.beta * omega / 2.0
    }
}
