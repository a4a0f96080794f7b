//! Natural frequencies and mode shapes: K φ = ω² M φ.
//!
//! With the Cholesky factor M = L Lᵀ the generalized problem becomes the
//! standard symmetric one (L⁻¹ K L⁻ᵀ) y = ω² y, φ = L⁻ᵀ y, solved densely
//! (modal analysis is an offline query; the per-step solver never does this).
//! Mode shapes are mass-normalised, φᵀ M φ = 1, and signed so that their
//! largest entry is positive.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::fem::band::SymBand;
use crate::fem::system::Rayleigh;

/// One natural mode.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Angular frequency ω, rad/s.
    pub omega: f64,
    /// Mass-normalised shape, one entry per DOF.
    pub shape: Vec<f64>,
}

/// Why modal analysis failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModesError {
    /// M is not positive definite.
    #[error("mass matrix is not positive definite")]
    MassNotPositiveDefinite,
    /// K has a negative eigenvalue beyond round-off.
    #[error("stiffness matrix has a negative eigenvalue {0} (ω² ); the structure is unstable")]
    NegativeStiffness(f64),
    /// The system has no elastic mode (every mode is a rigid-body one).
    #[error("the system has no elastic mode")]
    NoElasticMode,
}

/// All modes of (K, M), by ascending frequency.
///
/// # Errors
/// [`ModesError`] if M is not positive definite or K is indefinite.
pub fn natural_modes(m: &SymBand, k: &SymBand) -> Result<Vec<Mode>, ModesError> {
    let md = m.to_dense();
    let kd = k.to_dense();
    let chol = md
        .clone()
        .cholesky()
        .ok_or(ModesError::MassNotPositiveDefinite)?;
    let l = chol.l();
    let n = md.nrows();
    // A = L⁻¹ K L⁻ᵀ: solve L X = K, then L Aᵀ = Xᵀ.
    let x = l
        .solve_lower_triangular(&kd)
        .ok_or(ModesError::MassNotPositiveDefinite)?;
    let a = l
        .solve_lower_triangular(&x.transpose())
        .ok_or(ModesError::MassNotPositiveDefinite)?;
    let a = (&a + a.transpose()) * 0.5;
    let eig = SymmetricEigen::new(a);
    let lt = l.transpose();
    let scale = eig.eigenvalues.amax();
    let mut modes = Vec::with_capacity(n);
    for i in 0..n {
        let lam = eig.eigenvalues[i];
        if lam < -1e-10 * scale {
            return Err(ModesError::NegativeStiffness(lam));
        }
        let y: DVector<f64> = eig.eigenvectors.column(i).into();
        let mut phi = lt
            .solve_upper_triangular(&y)
            .ok_or(ModesError::MassNotPositiveDefinite)?;
        let big = phi
            .iter()
            .copied()
            .fold(0.0f64, |acc, v| if v.abs() > acc.abs() { v } else { acc });
        if big < 0.0 {
            phi = -phi;
        }
        let omega = lam.max(0.0).sqrt();
        modes.push(Mode {
            frequency_hz: omega / (2.0 * std::f64::consts::PI),
            omega,
            shape: phi.iter().copied().collect(),
        });
    }
    modes.sort_by(|a, b| a.omega.total_cmp(&b.omega));
    Ok(modes)
}

/// The damping ratio of each mode under Rayleigh damping.
pub fn damping_ratios(modes: &[Mode], damping: Rayleigh) -> Vec<f64> {
    modes
        .iter()
        .map(|m| damping.damping_ratio(m.omega))
        .collect()
}

/// φᵀ A φ for a dense symmetric matrix (for orthogonality checks).
pub fn quadratic_form(a: &DMatrix<f64>, x: &[f64], y: &[f64]) -> f64 {
    let xv = DVector::from_column_slice(x);
    let yv = DVector::from_column_slice(y);
    xv.dot(&(a * yv))
}
