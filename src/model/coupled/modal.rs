//! The coupled model linearised about rest, and its energy.
//!
//! The generalized mass M̂(z) is the residual's linear part in z̈ at ż = 0,
//! formed column by column, M̂ eⱼ = res(z, 0, eⱼ) − res(z, 0, 0), with the
//! applied forces off; the stiffness is the links' elastic K (none on φ).
//! The natural modes at a crank angle solve K x = ω² M̂ x with the crank
//! free, so the rigid-body mode comes out at ω = 0 and is dropped. The
//! energy is ½ żᵀ M̂ ż plus the links' strain energy, and the damping's
//! power q̇ᵀ C q̇.

use nalgebra::{DMatrix, DVector};

use super::hub;
use super::residual::Which;
use super::Coupled;
use crate::fem::band::SymBand;
use crate::mechanism::TorqueLaw;
use crate::model::{LoadConfig, ModalAnalysis, ModelConfig};
use crate::solver::modes::{natural_modes, ModesError};

impl Coupled {
    /// Generalized mass M̂(z) (dense) at the committed configuration, by
    /// the residual's linearity in z̈ at ż = 0.
    pub(super) fn mass_matrix(&mut self) -> Result<DMatrix<f64>, hub::NoClosure> {
        let n = self.z.len();
        let saved = (self.zd.clone(), self.zdd.clone(), self.load, self.law);
        self.zd.fill(0.0);
        self.zdd.fill(0.0);
        self.load = LoadConfig::default();
        self.law = TorqueLaw { mt0: 0.0, mt1: 0.0 };
        self.residual(Which::Committed, 0.0)?;
        let base = self.res.clone();
        let mut m = DMatrix::zeros(n, n);
        for j in 0..n {
            self.zdd.fill(0.0);
            self.zdd[j] = 1.0;
            self.residual(Which::Committed, 0.0)?;
            for i in 0..n {
                m[(i, j)] = self.res[i] - base[i];
            }
        }
        (self.zd, self.zdd, self.load, self.law) = saved;
        Ok((&m + m.transpose()) * 0.5)
    }

    /// The elastic stiffness over z (dense): both links' K, none on φ.
    fn stiffness_matrix(&self) -> DMatrix<f64> {
        let n = self.z.len();
        let mut k = DMatrix::zeros(n, n);
        for part in [&self.crank, &self.rod] {
            let (_, kb) = part.body.dense_matrices();
            let n = part.body.n;
            k.view_mut((part.offset, part.offset), (n, n))
                .copy_from(&kb);
        }
        k
    }

    /// Natural modes linearised about the rest configuration at crank
    /// angle `phi`, the crank free: the rigid-body (zero-frequency) modes
    /// are counted and dropped.
    ///
    /// # Errors
    /// [`ModesError`] if the frozen system is not a valid eigenproblem.
    pub fn modes(config: &ModelConfig, phi: f64) -> Result<ModalAnalysis, ModesError> {
        let cfg = config
            .edited(|r| {
                r.initial.angle = phi;
                r.initial.speed = 0.0;
                // The physical modes: the step's algorithmic mass is not
                // the links'.
                r.period_correction = false;
            })
            .map_err(|_| ModesError::MassNotPositiveDefinite)?;
        let mut c = Coupled::new(&cfg).map_err(|_| ModesError::MassNotPositiveDefinite)?;
        c.z.fill(0.0);
        c.z[0] = phi;
        let m = c
            .mass_matrix()
            .map_err(|_| ModesError::MassNotPositiveDefinite)?;
        let k = c.stiffness_matrix();
        let n = m.nrows();
        let band = |a: &DMatrix<f64>| {
            let mut s = SymBand::new(n, n - 1);
            for i in 0..n {
                for j in 0..=i {
                    s.add(i, j, a[(i, j)]);
                }
            }
            s
        };
        let all = natural_modes(&band(&m), &band(&k))?;
        let top = all.last().map_or(0.0, |m| m.omega);
        // Zero frequencies come out at round-off of the largest ω²: below
        // 10⁻⁶ of the largest ω is a rigid-body mode.
        let rigid = all.iter().filter(|m| m.omega < 1e-6 * top).count();
        Ok(ModalAnalysis {
            modes: all.into_iter().skip(rigid).collect(),
            rigid_modes_dropped: rigid,
            damping: cfg.rayleigh(),
            // The shapes are over z = (φ, q_crank, q_rod).
            dof_names: std::iter::once("phi".to_string())
                .chain(c.dof_names.iter().cloned())
                .collect(),
        })
    }

    /// The power the Rayleigh damping dissipates, q̇ᵀ C q̇, W.
    pub fn damping_power(&self) -> f64 {
        let (alpha, beta) = (self.damping.alpha, self.damping.beta);
        [&self.crank, &self.rod]
            .iter()
            .map(|p| p.body.damping_power(p.coords(&self.zd), alpha, beta))
            .sum()
    }

    /// Total mechanical energy: kinetic (½ żᵀM̂ż, the physical mass, not
    /// the period correction's) plus strain (with the geometric part), J.
    /// Allocates (a check, not a step).
    ///
    /// # Errors
    /// If the configuration does not close.
    pub fn energy(&mut self) -> Result<(f64, f64), hub::NoClosure> {
        let mut m = self.mass_matrix()?;
        for part in [&self.crank, &self.rod] {
            if let Some(dm) = &part.dm {
                let n = part.body.n;
                for i in 0..n {
                    for j in 0..n {
                        m[(part.offset + i, part.offset + j)] -= dm[i * n + j];
                    }
                }
            }
        }
        let zd = DVector::from_column_slice(&self.zd);
        let t = 0.5 * zd.dot(&(&m * &zd));
        let u = self.crank.body.strain_energy(self.crank.coords(&self.z))
            + self.rod.body.strain_energy(self.rod.coords(&self.z));
        Ok((t, u))
    }
}
