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
        self.unloaded_at_rest(|c| {
            let n = c.z.len();
            c.residual(Which::Committed, 0.0)?;
            let base = c.res.clone();
            let mut m = DMatrix::zeros(n, n);
            for j in 0..n {
                c.mass_column(j, &base, m.column_mut(j).as_mut_slice())?;
            }
            Ok((&m + m.transpose()) * 0.5)
        })
    }

    /// Forms again the hub's rows and columns (φ, p_A, v_A, p_B) of `m`,
    /// a [`Coupled::mass_matrix`] of another configuration, at the
    /// committed one: five residuals instead of n + 1. The rest of M̂ is
    /// each link's own mass over its interior (in its own frame, the same
    /// at every configuration), and the links' interiors couple only
    /// through the hub, so `m` is then this configuration's mass matrix
    /// (the test below compares the two over a turn).
    pub(super) fn refresh_hub_mass(&mut self, m: &mut DMatrix<f64>) -> Result<(), hub::NoClosure> {
        self.unloaded_at_rest(|c| {
            let n = c.z.len();
            c.residual(Which::Committed, 0.0)?;
            let base = c.res.clone();
            let hub = c.hub_at;
            let mut cols = [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            for (col, &j) in cols.iter_mut().zip(&hub) {
                c.mass_column(j, &base, col)?;
            }
            // As `mass_matrix` symmetrises: a hub entry is the mean of its
            // two columns' values, any other row from its hub column.
            for (a, &j) in hub.iter().enumerate() {
                for i in 0..n {
                    let v = match hub.iter().position(|&h| h == i) {
                        Some(b) => 0.5 * (cols[a][i] + cols[b][j]),
                        None => cols[a][i],
                    };
                    m[(i, j)] = v;
                    m[(j, i)] = v;
                }
            }
            Ok(())
        })
    }

    /// Column `j` of M̂ into `col`: the residual at z̈ = eⱼ less `base`,
    /// the residual at z̈ = 0 (inside `unloaded_at_rest`).
    fn mass_column(
        &mut self,
        j: usize,
        base: &[f64],
        col: &mut [f64],
    ) -> Result<(), hub::NoClosure> {
        self.zdd.fill(0.0);
        self.zdd[j] = 1.0;
        self.residual(Which::Committed, 0.0)?;
        for ((c, r), b) in col.iter_mut().zip(&self.res).zip(base) {
            *c = r - b;
        }
        Ok(())
    }

    /// Runs `f` at the committed configuration at rest (ż = z̈ = 0) with
    /// the applied forces off, and restores the rates, accelerations and
    /// forces afterwards, whatever `f` returns.
    fn unloaded_at_rest<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> T {
        let saved = (self.zd.clone(), self.zdd.clone(), self.load, self.law);
        self.zd.fill(0.0);
        self.zdd.fill(0.0);
        self.load = LoadConfig::default();
        self.law = TorqueLaw { mt0: 0.0, mt1: 0.0 };
        let out = f(self);
        (self.zd, self.zdd, self.load, self.law) = saved;
        out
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
            for (i, j, d) in part.dm_entries() {
                m[(part.offset + i, part.offset + j)] -= d;
            }
        }
        let zd = DVector::from_column_slice(&self.zd);
        let t = 0.5 * zd.dot(&(&m * &zd));
        let u = self.crank.body.strain_energy(self.crank.coords(&self.z))
            + self.rod.body.strain_energy(self.rod.coords(&self.z));
        Ok((t, u))
    }
}

#[cfg(test)]
mod tests {
    use super::Coupled;
    use crate::model::ModelConfig;

    /// The paper's mechanism, coupled at n_rod = 8, at step `dt`, with or
    /// without the period correction.
    fn at(dt: f64, corrected: bool) -> ModelConfig {
        ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.formulation = crate::model::FormulationKind::Coupled;
                r.mesh.n_rod = 8;
                r.period_correction = corrected;
                r.dt = dt;
            })
            .expect("a valid config")
    }

    /// The hub's rows and columns formed again at each of a turn's crank
    /// angles and deflections, over the mass matrix of the start, give the
    /// whole matrix formed there (the interiors' blocks do not depend on
    /// the configuration), to rounding: each entry is a difference of two
    /// residuals that hold the elastic forces K q, so both matrices carry
    /// errors of ~ε × max |res(z, 0, 0)|; 10³ of those leave room for the
    /// sums inside a residual and are still ~10⁻⁸ of the hub entries'
    /// change over the turn.
    #[test]
    fn the_hub_refresh_gives_the_whole_mass_matrix() {
        let mut c = Coupled::new(&at(2.5e-4, true)).expect("a corrected start");
        let mut m = c.mass_matrix().expect("closes at the start");
        let mut changed = 0.0_f64;
        for k in 1..12 {
            c.z.fill(0.0);
            c.z[0] = std::f64::consts::TAU * f64::from(k) / 12.0 + 0.1;
            // The elastic coordinates too: the interiors' mass must not
            // depend on them either.
            for (i, v) in c.z.iter_mut().enumerate().skip(1) {
                *v = 1e-5 * ((i * 7 % 5) as f64 - 2.0);
            }
            let whole = c.mass_matrix().expect("closes");
            changed = changed.max((&whole - &m).amax());
            c.refresh_hub_mass(&mut m).expect("closes");
            c.zd.fill(0.0);
            c.zdd.fill(0.0);
            c.residual(super::Which::Committed, 0.0).expect("closes");
            let base = c.res.iter().fold(whole.amax(), |a, r| a.max(r.abs()));
            let diff = (&whole - &m).amax();
            let tol = 1e3 * f64::EPSILON * base;
            assert!(diff <= tol, "at φ = {}: {diff:e} against {tol:e}", c.z[0]);
        }
        // The check can fail: the hub's entries move with the angle.
        assert!(
            changed > 1e-3 * m.amax(),
            "the mass moved by {changed:e} only"
        );
        println!("hub entries moved by up to {changed:e} of {:e}", m.amax());
    }

    /// The energy is the physical one with the period correction on: at
    /// the same state, a corrected engine's kinetic energy is the plain
    /// engine's (its algorithmic mass M′ is taken back out), to rounding:
    /// ε-sized differences in the mass matrix's entries, summed over its
    /// ~n² = 900 products, are ~2·10⁻¹³ of the energy; 10⁻¹² is allowed
    /// (measured: equal). ½żᵀΔMż, what would be left without it, is 10⁻⁸
    /// of the energy after 0.1 s (the elastic rates are small beside the
    /// rigid motion's) and must exceed the tolerance a hundredfold, so the
    /// check can fail.
    #[test]
    fn the_energy_takes_the_algorithmic_mass_out() {
        let mut c = Coupled::new(&at(2.5e-4, true)).expect("a corrected start");
        let mut p = Coupled::new(&at(2.5e-4, false)).expect("a plain start");
        let dt = c.dt;
        for k in 1..=400 {
            crate::model::Formulation::step(&mut c, f64::from(k) * dt, 0.0).expect("a step");
        }
        p.z.copy_from_slice(&c.z);
        p.zd.copy_from_slice(&c.zd);
        let (tc, uc) = c.energy().expect("closes");
        let (tp, up) = p.energy().expect("closes");
        assert_eq!(uc, up, "the strain energy is the same function of z");
        let tol = 1e-12 * tp;
        assert!((tc - tp).abs() <= tol, "{tc:e} against {tp:e}");
        // ½żᵀΔMż, what the correction would have added.
        let dm: f64 = {
            let q = c.rod.coords(&c.zd);
            c.rod
                .dm_entries()
                .map(|(i, j, d)| 0.5 * q[i] * d * q[j])
                .sum()
        };
        println!(
            "kinetic {tp:e}, off by {:e}, the correction's share {dm:e}",
            tc - tp
        );
        assert!(dm.abs() > 100.0 * tol, "ΔM's share {dm:e} of {tp:e}");
    }

    /// The step size guard takes the corrected first mode's period error
    /// for nought (`Resolution`), but the mass is formed from the rod's
    /// own modes, not the mechanism's. The mechanism's first mode at φ = 0
    /// (262.69 Hz, crank free, as `first_mode_resolution` takes it),
    /// stepped by the trapezoidal rule on the corrected mass, keeps its
    /// period within 0.02 % at the steps a 1-kHz plant takes, a fortieth
    /// of the guard's limit (0.82 %), where the plain rule's is 0.23 % at
    /// 10⁻⁴ s and 5.4 % at 5·10⁻⁴ s (measured: 0.0000, 0.0009, 0.0027
    /// and 0.0142 % short; the rounding in the mass matrices, residual
    /// differences, is below the 10⁻⁴-s case's 5·10⁻⁷).
    #[test]
    fn the_mechanisms_first_mode_keeps_its_period_with_the_correction() {
        use crate::solver::period::tests::eig;
        for dt in [1e-4, 2.5e-4, 1.0 / 3000.0, 5e-4] {
            let mut c = Coupled::new(&at(dt, true)).expect("a corrected start");
            let mut p = Coupled::new(&at(dt, false)).expect("a plain start");
            // φ = 0 at rest: the committed state after `new`.
            let corrected = c.mass_matrix().expect("closes");
            let plain = p.mass_matrix().expect("closes");
            let k = p.stiffness_matrix();
            // Mode 0 is the rigid rotation (ω² at rounding).
            let (w, w_mod) = (eig(&k, &plain)[1].sqrt(), eig(&k, &corrected)[1].sqrt());
            let f1 = w / std::f64::consts::TAU;
            assert!((262.0..263.5).contains(&f1), "the first mode at {f1} Hz");
            // The rule steps ω′ at (2/Δt) atan(ω′Δt/2): the period's error.
            let stepped = |om: f64| w / (2.0 / dt * (om * dt / 2.0).atan()) - 1.0;
            let (e_plain, e_corrected) = (stepped(w), stepped(w_mod));
            println!(
                "dt {dt:e}: period error plain {:.4} %, corrected {:.4} %",
                100.0 * e_plain,
                100.0 * e_corrected
            );
            assert!(e_plain > 2e-3, "{dt}: plain {e_plain:e}");
            assert!(e_corrected.abs() <= 2e-4, "{dt}: corrected {e_corrected:e}");
        }
    }
}
