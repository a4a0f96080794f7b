//! The motor between the torque command and the crank shaft, stepped with
//! the solver.
//!
//! The drive's current loop follows the command u, limited to the torque
//! limit L, as a first-order lag of time constant τ, taken exactly for a
//! command held over the step h (zero-order hold):
//!
//! ```text
//! τ_m(t + h) = ū + (τ_m(t) − ū) e^(−h/τ),    ū = clamp(u, −L, L),
//! ```
//!
//! so a step of u from rest is applied as ū (1 − e^(−t/τ)). With a
//! no-load speed ω₀ the back-EMF leaves the torque-speed line of a DC
//! motor (Isaac Lab's `DCMotor`):
//!
//! ```text
//! τ_m ∈ [ L·(−1 − ω/ω₀), L·(1 − ω/ω₀) ] ∩ [−L, L],   the upper bound ≥ 0, the lower ≤ 0,
//! ```
//!
//! so motoring torque falls linearly to 0 at ω₀. The shaft gets the motor
//! torque less friction, Coulomb F_c (regularised over |ω| < ω_s, so that
//! the crank can stand still) and viscous b:
//!
//! ```text
//! τ = τ_m − F_c·clamp(ω/ω_s, −1, 1) − b·ω.
//! ```
//!
//! ω is the crank speed at the step's start. The faults `off` (the motor
//! gives 0), `stuck` (the motor holds its torque) and `derated` (L times a
//! factor) act on the motor; friction stays.

use super::config::ActuatorConfig;
use super::faults::Effects;
use crate::sim::Shaft;

/// The speed under which Coulomb friction is linear in the speed, rad/s:
/// a crank at rest stays at rest under a torque below F_c. Small against
/// any speed a controller holds (0.01 rad/s, 0.1 rpm); the friction's
/// slope F_c/ω_s stays far within what the explicit evaluation per step
/// takes (h·F_c/(ω_s J) ≪ 1 for hil.yaml's F_c and the crank's inertia).
pub const STICTION_SPEED: f64 = 0.01;

/// The motor (see the module documentation).
#[derive(Debug, Clone)]
pub struct Actuator {
    cfg: ActuatorConfig,
    /// e^(−h/τ) (0: no lag).
    decay: f64,
    /// The motor torque, N·m.
    torque: f64,
    /// The faults of the tick.
    fx: Effects,
    /// Everything ideal and no fault: the command passes as it is.
    ideal: bool,
}

impl Actuator {
    /// The motor of `cfg`, stepped every `dt` s, at rest.
    pub fn new(cfg: &ActuatorConfig, dt: f64) -> Self {
        Actuator {
            decay: if cfg.time_constant > 0.0 {
                (-dt / cfg.time_constant).exp()
            } else {
                0.0
            },
            cfg: cfg.clone(),
            torque: 0.0,
            fx: Effects::NONE,
            ideal: cfg.is_ideal(),
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.torque = 0.0;
        self.fx = Effects::NONE;
        self.ideal = self.cfg.is_ideal();
    }

    /// The faults of the next tick.
    pub fn set_effects(&mut self, fx: &Effects) {
        self.fx = *fx;
        self.ideal = self.cfg.is_ideal()
            && !fx.actuator_off
            && !fx.actuator_stuck
            && fx.actuator_derate == 1.0;
    }

    /// The motor torque of the last step, N·m.
    pub fn motor_torque(&self) -> f64 {
        self.torque
    }
}

impl Shaft for Actuator {
    fn torque(&mut self, command: f64, omega: impl FnOnce() -> f64) -> f64 {
        if self.ideal {
            self.torque = command;
            return command;
        }
        let c = &self.cfg;
        let limit = c.torque_limit * self.fx.actuator_derate;
        if !self.fx.actuator_stuck {
            let target = if self.fx.actuator_off {
                0.0
            } else {
                command.clamp(-limit, limit)
            };
            self.torque = target + (self.torque - target) * self.decay;
        }
        let w = omega();
        let (lo, hi) = if c.no_load_speed.is_finite() {
            let r = w / c.no_load_speed;
            (
                (limit * (-1.0 - r)).clamp(-limit, 0.0),
                (limit * (1.0 - r)).clamp(0.0, limit),
            )
        } else {
            (-limit, limit)
        };
        let motor = if self.fx.actuator_off {
            0.0
        } else {
            self.torque.clamp(lo, hi)
        };
        motor - c.friction_coulomb * (w / STICTION_SPEED).clamp(-1.0, 1.0) - c.friction_viscous * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ActuatorConfig {
        ActuatorConfig {
            time_constant: 2e-3,
            torque_limit: 1.5,
            no_load_speed: f64::INFINITY,
            friction_coulomb: 0.0,
            friction_viscous: 0.0,
        }
    }

    /// A step of 1 N·m from rest: after k steps of 10 µs the torque is
    /// 1 − e^(−k h/τ), to the round-off of k multiplications (1e-15 each).
    #[test]
    fn a_step_is_a_first_order_lag() {
        let h = 1e-5;
        let mut a = Actuator::new(&cfg(), h);
        for k in 1..=2000 {
            let t = a.torque(1.0, || 0.0);
            let want = 1.0 - (-(k as f64) * h / 2e-3).exp();
            assert!(
                (t - want).abs() < 1e-15 * k as f64,
                "step {k}: {t} against {want}"
            );
        }
    }

    /// The limit holds; the back-EMF line takes the motoring torque to 0
    /// at the no-load speed and leaves braking torque alone; friction
    /// opposes the motion, Coulomb and viscous.
    #[test]
    fn limits_and_friction() {
        let c = ActuatorConfig {
            time_constant: 0.0,
            no_load_speed: 100.0,
            ..cfg()
        };
        let mut a = Actuator::new(&c, 1e-5);
        assert_eq!(a.torque(5.0, || 0.0), 1.5);
        assert_eq!(a.torque(-5.0, || 0.0), -1.5);
        assert!((a.torque(5.0, || 40.0) - 1.5 * 0.6).abs() < 1e-15);
        assert_eq!(a.torque(5.0, || 120.0), 0.0);
        assert_eq!(a.torque(-5.0, || 40.0), -1.5);
        assert!((a.torque(-5.0, || -40.0) + 0.9).abs() < 1e-15);
        let f = ActuatorConfig {
            friction_coulomb: 0.02,
            friction_viscous: 1e-4,
            ..c
        };
        let mut a = Actuator::new(&f, 1e-5);
        assert!((a.torque(0.0, || 10.0) - (-0.02 - 1e-3)).abs() < 1e-15);
        assert!((a.torque(0.0, || -10.0) - (0.02 + 1e-3)).abs() < 1e-15);
        assert!((a.torque(0.0, || 0.005) - (-0.01 - 5e-7)).abs() < 1e-15);
    }

    /// Faults: off gives no motor torque, stuck holds it while the
    /// command changes, derated scales the limit; an ideal motor passes
    /// the command to the bit.
    #[test]
    fn faults_act_on_the_motor() {
        let mut a = Actuator::new(&cfg(), 1e-5);
        for _ in 0..100 {
            a.torque(1.0, || 0.0);
        }
        let held = a.motor_torque();
        a.set_effects(&Effects {
            actuator_stuck: true,
            ..Effects::NONE
        });
        assert_eq!(a.torque(-1.0, || 0.0), held);
        a.set_effects(&Effects {
            actuator_off: true,
            ..Effects::NONE
        });
        assert_eq!(a.torque(1.0, || 0.0), 0.0);
        let mut d = Actuator::new(
            &ActuatorConfig {
                time_constant: 0.0,
                ..cfg()
            },
            1e-5,
        );
        d.set_effects(&Effects {
            actuator_derate: 0.5,
            ..Effects::NONE
        });
        assert_eq!(d.torque(5.0, || 0.0), 0.75);
        let mut ideal = Actuator::new(&ActuatorConfig::default(), 1e-5);
        assert_eq!(ideal.torque(0.123456789, || f64::NAN), 0.123456789);
    }
}
