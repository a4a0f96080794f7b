//! Where the connecting rod goes unstable: Floquet multipliers of the
//! elastic motion at a constant crank speed.
//!
//! With the crank turning at a constant φ̇ = ω (φ = ωt, the rigid motion
//! prescribed, as a speed-controlled drive holds it) the paper's KED
//! equations (eq. 6) are linear in the elastic displacements x with
//! T-periodic coefficients, T = 2π/ω: the element matrices are constant
//! in the link frames, but the frames turn with φ and ψ(φ), the joints
//! couple them at the turning angle ψ − φ, and the guide holds B's global
//! w while the slider's mass acts along global x, which the rod sees
//! turning. The rigid motion's inertial load ẍ₀ only forces them. For
//! ẏ = A(t) y + f(t), y = (x, ẋ), a revolution maps y(0) to
//! y(T) = Φ y(0) + g, Φ the monodromy matrix; its eigenvalues μ are the
//! Floquet multipliers. The motion is stable where every |μ| < 1 (each
//! vibration decays by |μ| a revolution) and unstable where one |μ| > 1:
//! a vibration grows by |μ| each revolution, a parametric resonance, near
//! ω = 2ωₖ/j for a natural frequency ωₖ and j = 1, 2, ….
//!
//! Φ is formed column by column, over one revolution in N = round(T/Δt)
//! Newmark steps of T/N: the run from rest and one run for each
//! coordinate of y started off by εⱼ, Φ eⱼ = (y(T; εⱼeⱼ) − y(T; 0)) / εⱼ.
//! The equations being linear, the forcing cancels in the difference and
//! the columns are exact but for round-off; the multipliers are those of
//! Newmark's discrete map, the continuous ones' to O(Δt²) (the
//! trapezoidal rule neither damps nor excites a mode).
//!
//! The map holds where the model does: a speed whose periodic response
//! passes the small-strain bound is reported as outside the model.
//!
//! In the coupled formulation (the config's `formulation: coupled`, the
//! crank held by `model::coupled::Options::drive`) the equations are
//! nonlinear and keep the geometric stiffness of the rod's axial
//! inertial load, the classic cause of parametric instability in a
//! high-speed slider-crank. They are linearised about their periodic
//! response, found by shooting: Newton on y(T; y₀) − y₀ = 0 with the
//! monodromy matrix along the current trajectory, (Φ − I) δ = −(y(T) − y₀),
//! until the orbit closes to 10⁻¹¹ m; Φ there gives the multipliers. (In
//! KED the same iteration closes in one step.) Each run takes three
//! Newton iterations every step: the stopping rule would end a base and a
//! perturbed run after different counts, at a remainder larger than a
//! perturbation's effect.

use nalgebra::DMatrix;

use crate::mechanism::Motion;
use crate::model::coupled::{Coupled, Options};
use crate::model::ked::step::CondensedKed;
use crate::model::ked::KedModel;
use crate::model::{Formulation, FormulationKind, ModelConfig, StartError};
use crate::solver::newmark::Newmark;

/// Perturbation of an elastic coordinate, m or rad: far above round-off
/// of the forced response (µm), far below where the equations' nonlinear
/// terms would show (they enter as ε² against ε).
const EPS_Q: f64 = 1e-9;

/// Perturbation of an elastic rate: ε_q times 1000 /s, a rate of the
/// order of the first modes' frequencies, so that both halves of Φ are of
/// like size (the multipliers do not depend on the scaling).
const EPS_V: f64 = 1e-6;

/// The multipliers at one crank speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Floquet {
    /// Crank speed ω, rad/s.
    pub speed: f64,
    /// One revolution, s.
    pub period: f64,
    /// Steps per revolution.
    pub steps: u64,
    /// The largest |μ|.
    pub largest: f64,
    /// The multiplier of largest size, as (re, im).
    pub dominant: (f64, f64),
    /// The largest |mid_defl| over the revolution from rest, m.
    pub peak_deflection: f64,
    /// Whether that revolution stayed within the small-strain model
    /// (|mid_defl| ≤ 1 % of the rod, every step finite and closing): else
    /// the multipliers describe nothing real, and `largest` is NaN where
    /// a step failed.
    pub within_model: bool,
    /// Whether the shooting found the periodic response (its orbit closed
    /// to 10⁻¹¹ m). Where it did not (an unstable orbit whose iterates
    /// approach it slowly), the multipliers are those about the last
    /// iterate, a revolution within the model: their verdict (a growth of
    /// |μ| > 1) holds, their value is the iterate's.
    pub orbit_closed: bool,
    /// The start of that revolution, y = (q, q̇): the periodic response's
    /// state at φ = 0 where the orbit closed (empty outside the model).
    pub orbit: Vec<f64>,
}

impl Floquet {
    /// Whether a small vibration grows within the model: |μ| above 1 by
    /// more than the differences' error (O(ε) relative, 1e-9 here) and
    /// by enough to matter (1e-6: a vibration growing so slowly takes 10⁶
    /// revolutions to grow e-fold, long past any damping's margin).
    pub fn unstable(&self) -> bool {
        self.within_model && self.largest > 1.0 + 1e-6
    }

    /// The growth (or decay) rate of the dominant vibration, 1/s:
    /// ln |μ| / T.
    pub fn growth_rate(&self) -> f64 {
        self.largest.ln() / self.period
    }
}

/// Why the multipliers could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    /// The crank speed is not a positive finite number.
    #[error("crank speed {0} rad/s must be positive")]
    Speed(f64),
    /// The config cannot be run at this speed.
    #[error("cannot set up the mechanism at {speed} rad/s")]
    Config {
        /// The speed.
        speed: f64,
        /// What was refused.
        #[source]
        source: crate::model::InvalidConfig,
    },
    /// The model cannot start.
    #[error("cannot start the mechanism at {speed} rad/s")]
    Start {
        /// The speed.
        speed: f64,
        /// Why.
        #[source]
        source: StartError,
    },
}

/// Shooting iterations at most (a linear system closes in one; the
/// coupled model in two or three where it is stable).
const SHOOTING: usize = 20;

/// The Floquet multipliers of `config`'s mechanism, in its formulation,
/// with the crank held at `speed`, about the periodic response.
///
/// # Errors
/// [`StabilityError`] if the speed is not positive or the mechanism
/// cannot start. A step that fails, or a periodic response that is not
/// found or leaves the small-strain bound, is the mechanism outside its
/// model (`within_model` false), not an error.
pub fn floquet(config: &ModelConfig, speed: f64) -> Result<Floquet, StabilityError> {
    let mut held = Held::new(config, speed)?;
    let n = held.state_len();
    let beyond = |held: &Held, peak: f64| Floquet {
        speed,
        period: held.period,
        steps: held.steps,
        largest: f64::NAN,
        dominant: (f64::NAN, f64::NAN),
        peak_deflection: peak,
        within_model: false,
        orbit_closed: false,
        orbit: Vec::new(),
    };
    let scale = |i: usize| if i < n / 2 { EPS_Q } else { EPS_V };
    let bound = config.deflection_limit();
    let mut y = held.spun_up(config)?.unwrap_or_else(|| vec![0.0; n]);
    let mut phi = DMatrix::zeros(n, n);
    // The monodromy matrix and peak of the last iterate whose revolutions
    // all stayed finite.
    let mut good: Option<(DMatrix<f64>, f64, Vec<f64>)> = None;
    let mut closed = false;
    'shooting: for _ in 0..SHOOTING {
        let Some((end, peak)) = held.run(&y, 1)? else {
            break;
        };
        // The monodromy matrix about this trajectory, in coordinates
        // scaled by ε: its eigenvalues are those of the unscaled map (a
        // similarity), its entries of order one.
        let mut y0 = y.clone();
        for j in 0..n {
            y0.copy_from_slice(&y);
            y0[j] += scale(j);
            let Some((e, _)) = held.run(&y0, 1)? else {
                break 'shooting;
            };
            for i in 0..n {
                phi[(i, j)] = (e[i] - end[i]) / scale(i);
            }
        }
        good = Some((phi.clone(), peak, y.clone()));
        // The orbit's gap, scaled; closed at 10⁻² ε (10⁻¹¹ m).
        let gap: Vec<f64> = (0..n).map(|i| (end[i] - y[i]) / scale(i)).collect();
        if gap.iter().all(|g| g.abs() <= 1e-2) {
            closed = true;
            break;
        }
        let a = &phi - DMatrix::identity(n, n);
        let Some(delta) = a.lu().solve(&nalgebra::DVector::from_column_slice(&gap)) else {
            break;
        };
        // A damped step: at most the small-strain bound in any
        // displacement, so that an iterate far off the orbit does not
        // leave the model that the orbit may lie within.
        let largest = (0..n / 2)
            .map(|i| (delta[i] * scale(i)).abs())
            .fold(0.0, f64::max);
        let damp = (bound / largest).min(1.0);
        for i in 0..n {
            y[i] -= damp * delta[i] * scale(i);
        }
    }
    let Some((phi, peak, orbit)) = good else {
        return Ok(beyond(&held, f64::NAN));
    };
    #[cfg(test)]
    if let Ok(mut last) = tests::LAST_PHI.lock() {
        *last = Some(phi.clone());
    }
    let (largest, dominant) = phi
        .complex_eigenvalues()
        .iter()
        .map(|mu| (mu.norm(), (mu.re, mu.im)))
        .fold(
            (0.0, (0.0, 0.0)),
            |best, x| if x.0 > best.0 { x } else { best },
        );
    Ok(Floquet {
        speed,
        period: held.period,
        steps: held.steps,
        largest,
        dominant,
        peak_deflection: peak,
        within_model: peak <= config.deflection_limit(),
        orbit_closed: closed,
        orbit,
    })
}

/// The plant a held run steps.
enum Plant {
    /// KED: the model and its integrator.
    Ked(Box<KedModel>, Box<CondensedKed>),
    /// The coupled model with its crank driven.
    Coupled(Box<Coupled>),
}

/// The mechanism with its crank held at a constant speed, in whole
/// revolutions of N steps.
struct Held {
    plant: Plant,
    speed: f64,
    period: f64,
    steps: u64,
    dt: f64,
}

impl Held {
    fn new(config: &ModelConfig, speed: f64) -> Result<Self, StabilityError> {
        if !(speed.is_finite() && speed > 0.0) {
            return Err(StabilityError::Speed(speed));
        }
        let period = std::f64::consts::TAU / speed;
        let steps = (period / config.dt).round().max(1.0) as u64;
        let dt = period / steps as f64;
        let cfg = config
            .edited(|r| {
                r.dt = dt;
                r.initial.angle = 0.0;
                r.initial.speed = speed;
            })
            .map_err(|source| StabilityError::Config { speed, source })?;
        let start = |source| StabilityError::Start { speed, source };
        let plant = match cfg.formulation {
            FormulationKind::Ked => {
                let model = KedModel::new(&cfg);
                let ked = CondensedKed::new(
                    model.mesh(),
                    dt,
                    Newmark::AVERAGE_ACCELERATION,
                    model.damping(),
                )
                .map_err(|e| start(StartError::Mass(e)))?;
                Plant::Ked(Box::new(model), Box::new(ked))
            }
            FormulationKind::Coupled => {
                let options = Options {
                    drive: Some(std::sync::Arc::new(move |t: f64| (speed * t, speed, 0.0))),
                    ..Options::default()
                };
                let mut c = Coupled::with_options(&cfg, options).map_err(start)?;
                c.set_newton(NEWTON, 0.0);
                Plant::Coupled(Box::new(c))
            }
        };
        Ok(Held {
            plant,
            speed,
            period,
            steps,
            dt,
        })
    }

    /// The coupled model's start for the shooting: the state a drive
    /// reaches when it spins the crank up from rest, over two revolutions'
    /// time at a constant acceleration (one revolution turned), then
    /// holds the speed for [`SPIN_UP`] revolutions; taken where φ is a
    /// whole number of turns. A nonlinear model can have more than one
    /// periodic response: this is the one a rig reaches, where a start at
    /// full speed from rest (a blow no drive gives) can lead the shooting
    /// to another. `None` for KED (linear: one response) or where the
    /// spin-up leaves the model.
    fn spun_up(&self, config: &ModelConfig) -> Result<Option<Vec<f64>>, StabilityError> {
        if !matches!(self.plant, Plant::Coupled(_)) {
            return Ok(None);
        }
        let (speed, dt, n) = (self.speed, self.dt, self.steps);
        let ramp = 2.0 * self.period;
        let drive = move |t: f64| {
            if t < ramp {
                (0.5 * speed * t * t / ramp, speed * t / ramp, speed / ramp)
            } else {
                (0.5 * speed * ramp + speed * (t - ramp), speed, 0.0)
            }
        };
        let cfg = config
            .edited(|r| {
                r.dt = dt;
                r.initial.angle = 0.0;
                r.initial.speed = 0.0;
            })
            .map_err(|source| StabilityError::Config { speed, source })?;
        let options = Options {
            drive: Some(std::sync::Arc::new(drive)),
            ..Options::default()
        };
        let mut c = Coupled::with_options(&cfg, options)
            .map_err(|source| StabilityError::Start { speed, source })?;
        for k in 1..=(2 + SPIN_UP) * n {
            if c.step(k as f64 * dt, 0.0).is_err() {
                return Ok(None);
            }
        }
        Ok(Some([&c.coordinates()[1..], &c.rates()[1..]].concat()))
    }

    /// The length of y = (q, q̇).
    fn state_len(&self) -> usize {
        match &self.plant {
            Plant::Ked(model, _) => 2 * model.mesh().n_dof(),
            Plant::Coupled(c) => 2 * (c.coordinates().len() - 1),
        }
    }

    /// The rigid motion at time t: φ = ωt, φ̇ = ω, φ̈ = 0.
    fn motion(model: &KedModel, speed: f64, t: f64) -> Motion {
        let mech = model.mechanism();
        mech.motion(mech.pose(speed * t), speed, 0.0)
    }

    /// `revolutions` from y = (q, q̇) at t = 0: y at the end and the
    /// largest |mid_defl| on the way, or `None` where a step failed.
    #[allow(clippy::type_complexity)]
    fn run(
        &mut self,
        y: &[f64],
        revolutions: u64,
    ) -> Result<Option<(Vec<f64>, f64)>, StabilityError> {
        let (speed, dt, steps) = (self.speed, self.dt, self.steps * revolutions);
        let start = |source| StabilityError::Start { speed, source };
        let (q, qd) = y.split_at(y.len() / 2);
        let mut peak = 0.0f64;
        let out = match &mut self.plant {
            Plant::Ked(model, ked) => {
                let mesh = model.mesh();
                let first = Self::motion(model, speed, 0.0);
                ked.start_at(mesh, &model.frame(&first), q, qd)
                    .map_err(|e| start(StartError::Mass(e)))?;
                for k in 1..=steps {
                    let mo = Self::motion(model, speed, k as f64 * dt);
                    let (crank, rod) = model.link_fields(&mo);
                    let slider = model.load().slider(mo.xb_dot);
                    if ked.step(&crank, &rod, mo.xb_ddot, slider).is_err() {
                        return Ok(None);
                    }
                    peak = peak.max(model.mid_deflection(&mo.pose, ked.x()).abs());
                }
                [ked.x(), ked.v()].concat()
            }
            Plant::Coupled(c) => {
                c.start_at(q, qd).map_err(start)?;
                for k in 1..=steps {
                    if c.step(k as f64 * dt, 0.0).is_err() {
                        return Ok(None);
                    }
                    peak = peak.max(c.probe().mid_defl.abs());
                }
                [&c.coordinates()[1..], &c.rates()[1..]].concat()
            }
        };
        Ok(Some((out, peak)))
    }
}

/// Revolutions at full speed after the spin-up, before the shooting
/// starts: long enough for the spin-up's own ringing to lose most of
/// its share (a few per cent per revolution at the paper's damping, the
/// rest the shooting removes).
const SPIN_UP: u64 = 3;

/// Newton iterations per step of the coupled model's held runs: the
/// third leaves ~10⁻¹² of the first correction (contraction 10⁻⁴ or
/// better), far below a perturbation's effect.
const NEWTON: usize = 3;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::modal_analysis;

    /// The last monodromy matrix `floquet` formed (for the checks here).
    pub(super) static LAST_PHI: std::sync::Mutex<Option<DMatrix<f64>>> =
        std::sync::Mutex::new(None);

    /// At a slow crank speed the rod's vibration barely feels the
    /// rotation, and the least-damped vibration is the first mode's: over
    /// one revolution T = 2π/ω it decays by exp(−ζ₁ω₁T), ζ₁ = βω₁/2 for
    /// stiffness-proportional damping. ω₁ is the frozen mechanism's first
    /// natural frequency with the crank held (`modal_analysis` of KED,
    /// 237.80 Hz on the paper's mechanism). Measured: 0.72847 at 20 rad/s
    /// against exp(−πβω₁²/ω) = 0.72838; the bound 1e-3 leaves room for
    /// the mode's variation with the crank angle and the speed.
    #[test]
    fn slow_speeds_decay_as_the_first_modes_damping_says() {
        let cfg = ModelConfig::paper_max_stiffness();
        let w1 = modal_analysis(&cfg, 0.0).unwrap().modes[0].omega;
        let beta = cfg.rayleigh().beta;
        for speed in [20.0, 40.0] {
            let f = floquet(&cfg, speed).unwrap();
            let want = (-std::f64::consts::PI * beta * w1 * w1 / speed).exp();
            assert!(f.within_model && !f.unstable(), "{f:?}");
            assert!(
                (f.largest - want).abs() < 1e-3 * want,
                "{speed} rad/s: {} against {want}",
                f.largest
            );
        }
    }

    /// Per revolution, the largest |mid_defl| of the response from rest
    /// held at `speed`, for up to `revolutions` (fewer where a step
    /// fails), and y at the end of each.
    fn response(
        config: &ModelConfig,
        speed: f64,
        revolutions: usize,
        y0: &[f64],
    ) -> Vec<(f64, Vec<f64>)> {
        let mut h = Held::new(config, speed).unwrap();
        let mut y = y0.to_vec();
        let mut out = Vec::new();
        for _ in 0..revolutions {
            let Some((end, peak)) = h.run(&y, 1).unwrap() else {
                break;
            };
            out.push((peak, end.clone()));
            y = end;
        }
        out
    }

    /// Both sides of a boundary of the map, against the time simulation
    /// held at constant speed (the coupled model, the paper's mechanism
    /// as config/hil.yaml has it, with a 1.2-kg slider, whose map has a
    /// narrow unstable band at 280 rad/s, just below the speeds whose
    /// response leaves the model). Two runs from the periodic response,
    /// one of them off by 10⁻⁹ m in one coordinate, for 30 revolutions:
    /// at 280 rad/s, where the map says unstable (|μ| 1.11), their gap
    /// grows as |μ|³⁰ within a factor of 3 (the other modes' share of the
    /// start); at 270 and 285 rad/s, where it says stable (|μ| 0.97), they
    /// stay within the bound and draw together, by at most 3|μ|³⁰.
    /// Exudyn's exact rod, held at these speeds, does the same
    /// (tests/exudyn.rs, `exudyns_rod_grows_where_the_map_says_unstable`).
    #[test]
    fn the_maps_verdict_matches_the_time_simulation() {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.formulation = FormulationKind::Coupled;
                r.slider.mass = 1.2;
            })
            .unwrap();
        let bound = cfg.deflection_limit();
        // Two runs from the map's start state, one of them off by 10⁻⁹ m
        // in one coordinate, for up to `revolutions` (as far as both run):
        // their gap after each, in units of the start's, and the runs'
        // peak deflection.
        let gaps = |f: &Floquet, revolutions: usize| {
            let mut off = f.orbit.clone();
            off[4] += 1e-9;
            let (a, b) = (
                response(&cfg, f.speed, revolutions, &f.orbit),
                response(&cfg, f.speed, revolutions, &off),
            );
            let m = f.orbit.len() / 2;
            let gap: Vec<f64> = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (0..m).map(|i| (x.1[i] - y.1[i]).abs()).fold(0.0, f64::max) / 1e-9)
                .collect();
            let peak = a.iter().map(|r| r.0).fold(0.0, f64::max);
            (gap, peak, a.len().min(b.len()))
        };
        let unstable = floquet(&cfg, 280.0).unwrap();
        assert!(unstable.within_model && unstable.unstable(), "{unstable:?}");
        assert!(unstable.largest > 1.05, "{unstable:?}");
        // Two runs from the periodic response, 1 nm apart: the gap grows
        // as the dominant multiplier says, |μ|³⁰ within a factor of 3 (the
        // other modes' share of the start).
        let (gap, peak, ran) = gaps(&unstable, 30);
        let growth = unstable.largest.powi(30);
        eprintln!(
            "280 rad/s: gap after 30 revolutions {:.3}, |μ|^30 {growth:.3}, peak {peak:.2e} m",
            gap[29]
        );
        assert_eq!(ran, 30, "280 rad/s: every revolution runs");
        assert!(
            gap[29] > 3.0 && gap[29] > growth / 3.0 && gap[29] < 3.0 * growth,
            "280 rad/s: {gap:?}"
        );
        for speed in [270.0, 285.0] {
            let stable = floquet(&cfg, speed).unwrap();
            assert!(
                stable.within_model && stable.orbit_closed && !stable.unstable(),
                "{stable:?}"
            );
            let (gap, peak, ran) = gaps(&stable, 30);
            assert_eq!(ran, 30, "{speed} rad/s: every revolution runs");
            let decay = stable.largest.powi(30);
            eprintln!("{speed} rad/s: gap after 30 revolutions {:.3}, |μ|^30 {decay:.3}, peak {peak:.2e} m", gap[29]);
            assert!(peak <= bound, "{speed}: {peak}");
            assert!(gap[29] < 1.0 && gap[29] < 3.0 * decay, "{speed}: {gap:?}");
        }
    }
}
