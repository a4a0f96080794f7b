//! The rig's instruments, between the simulator and the node: what a
//! controller under test reads and what acts on the crank, as on a real
//! test rig.
//!
//! - The command reaches the shaft through the motor ([`actuator`]): a
//!   current loop's lag, a torque limit, the back-EMF's torque-speed line
//!   and friction, stepped with the solver.
//! - Once per control tick the state is measured: the crank's encoder
//!   with its count, noise and delay, a velocity estimated from counts
//!   ([`encoder`]), and a strain gauge at the rod's midspan behind a
//!   bridge, an amplifier and an ADC ([`strain_gauge`]).
//! - Faults, scheduled or injected, change what a channel does
//!   ([`faults`]).
//!
//! Every random channel draws from its own stream of one seed ([`rng`]),
//! so a run is the same for a seed, bit for bit, and a replay of its
//! commands and injected faults reproduces its measurements. No I/O, no
//! DDS, no async; [`Rig::advance`] and [`Rig::measure`] allocate nothing.
//! With every instrument ideal (the keys absent) the measurements are the
//! model's values, to the bit.

pub mod actuator;
pub mod config;
pub mod encoder;
pub mod faults;
pub mod rng;
pub mod strain_gauge;

pub use actuator::Actuator;
pub use config::{RawRig, RigConfig, VelocityMode};
pub use encoder::{Encoder, EncoderReading};
pub use faults::{Channel, Fault, FaultError, FaultEvent, Kind, Origin, TooManyFaults};
pub use strain_gauge::{GaugeReading, StrainGauge};

use crate::fem::mesh::Link;
use crate::model::strength::Strength;
use crate::sim::{Simulator, State, StepError};
use faults::Faults;

/// What the instruments read at the end of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// The encoder's reading; `None` when it drops out.
    pub encoder: Option<EncoderReading>,
    /// The gauge's reading; `None` when it is not fitted.
    pub gauge: Option<GaugeReading>,
    /// The motor's torque at the tick's last step, N·m.
    pub motor_torque: f64,
}

/// The rig (see the module documentation).
#[derive(Debug, Clone)]
pub struct Rig {
    cfg: RigConfig,
    encoder: Encoder,
    actuator: Actuator,
    gauge: Option<StrainGauge>,
    faults: Faults,
    strength: Strength,
    /// Where the gauge sits, m from the rod's first node.
    gauge_at: f64,
    measurement: Measurement,
}

impl Rig {
    /// The rig of `cfg` on `sim`'s mechanism, measuring every `period` s
    /// (the control tick), at `sim`'s current state.
    pub fn new(cfg: &RigConfig, sim: &Simulator, period: f64) -> Self {
        let st = sim.state();
        let mut rig = Rig {
            encoder: Encoder::new(
                &cfg.encoder,
                cfg.velocity,
                cfg.velocity_filter_hz,
                period,
                cfg.seed,
                st.phi,
                st.omega,
            ),
            actuator: Actuator::new(&cfg.actuator, sim.dt()),
            gauge: cfg
                .strain_gauge
                .enabled
                .then(|| StrainGauge::new(&cfg.strain_gauge, cfg.seed)),
            faults: Faults::new(&cfg.faults, sim.dt()),
            strength: Strength::new(sim.config(), sim.node_info()),
            gauge_at: 0.5 * sim.config().rod.length,
            cfg: cfg.clone(),
            measurement: Measurement {
                encoder: None,
                gauge: None,
                motor_torque: 0.0,
            },
        };
        rig.reset(st);
        rig
    }

    /// Back to the start (the noise streams too) at `state`; the
    /// schedule stays, injected faults go.
    pub fn reset(&mut self, state: &State) {
        self.encoder.reset(state.phi, state.omega);
        self.actuator.reset();
        if let Some(g) = &mut self.gauge {
            g.reset();
        }
        self.faults.reset();
        self.measurement = Measurement {
            encoder: Some(EncoderReading {
                position: state.phi,
                velocity: state.omega,
                count: 0,
            }),
            gauge: None,
            motor_torque: 0.0,
        };
    }

    /// The configuration.
    pub fn config(&self) -> &RigConfig {
        &self.cfg
    }

    /// Injects `fault`, effective from the next tick.
    ///
    /// # Errors
    /// [`TooManyFaults`] when the room for faults is full.
    pub fn inject(&mut self, fault: Fault) -> Result<(), TooManyFaults> {
        self.faults.inject(fault)
    }

    /// Ends every active fault of `channel` (every channel: `None`) at
    /// the next tick.
    pub fn clear(&mut self, channel: Option<Channel>) {
        self.faults.clear(channel);
    }

    /// One control tick: starts and ends faults at its start, then
    /// advances `sim` by `steps` steps, `command` reaching the crank
    /// through the motor at each.
    ///
    /// # Errors
    /// [`StepError`] as [`Simulator::advance`].
    pub fn advance<'s>(
        &mut self,
        sim: &'s mut Simulator,
        steps: u64,
        command: f64,
    ) -> Result<&'s State, StepError> {
        let st = sim.state();
        let end = (st.step + steps) as f64 * sim.dt();
        self.faults.begin_tick(st.step, st.time, end);
        self.actuator.set_effects(self.faults.effects());
        sim.advance_through(steps, command, &mut self.actuator)
    }

    /// The instruments' reading of `state`, the state at the end of the
    /// tick just advanced.
    pub fn measure(&mut self, state: &State) -> &Measurement {
        let fx = *self.faults.effects();
        let enc = self.encoder.read(state.phi, state.omega, &fx);
        let strain = self
            .strength
            .bending_strain(state, Link::Rod, self.gauge_at)
            .unwrap_or(0.0);
        self.measurement = Measurement {
            encoder: (!fx.encoder_dropout).then_some(enc),
            gauge: self.gauge.as_mut().map(|g| g.read(strain, state.time, &fx)),
            motor_torque: self.actuator.motor_torque(),
        };
        &self.measurement
    }

    /// The last measurement.
    pub fn measurement(&self) -> &Measurement {
        &self.measurement
    }

    /// The faults that started or ended at the last tick's start.
    pub fn events(&self) -> &[FaultEvent] {
        self.faults.events()
    }

    /// The faults active in the last tick.
    pub fn active(&self) -> impl Iterator<Item = (&Fault, Origin)> {
        self.faults.active()
    }

    /// The strain one count of the gauge stands for, if fitted.
    pub fn strain_per_count(&self) -> Option<f64> {
        self.gauge.as_ref().map(StrainGauge::strain_per_count)
    }
}

#[cfg(test)]
mod tests {
    use super::config::{ActuatorConfig, EncoderConfig, RawActuator};
    use super::*;
    use crate::model::{FormulationKind, ModelConfig, TorqueSource};

    fn plant(kind: FormulationKind) -> Simulator {
        let cfg = ModelConfig::paper_max_stiffness()
            .edited(|r| {
                r.torque.source = TorqueSource::Command;
                r.formulation = kind;
            })
            .unwrap();
        Simulator::new(&cfg).unwrap()
    }

    fn rig_with(edit: impl FnOnce(&mut RawRig)) -> RigConfig {
        let mut raw = RawRig::default();
        edit(&mut raw);
        RigConfig::try_from(raw).unwrap()
    }

    /// An ideal rig: every tick's reading is the model's φ and φ̇ and its
    /// state the one a plain simulator reaches, to the bit.
    #[test]
    fn an_ideal_rig_reads_the_model_to_the_bit() {
        let mut a = plant(FormulationKind::Coupled);
        let mut b = plant(FormulationKind::Coupled);
        let mut rig = Rig::new(&RigConfig::default(), &a, 1e-3);
        for k in 0..200 {
            let c = 0.3 * ((k as f64) * 0.05).sin();
            let st = rig.advance(&mut a, 100, c).unwrap().clone();
            let m = *rig.measure(&st);
            let want = b.advance(100, c).unwrap();
            assert_eq!(st.phi.to_bits(), want.phi.to_bits());
            assert_eq!(st.mid_defl.to_bits(), want.mid_defl.to_bits());
            let e = m.encoder.unwrap();
            assert_eq!((e.position, e.velocity), (st.phi, st.omega));
            assert_eq!(st.torque_command, c);
        }
    }

    /// The motor's lag through the solver: a 0.5 N·m step from rest is
    /// applied as 0.5 (1 − e^(−t/τ)) at every step (the state's torque,
    /// the law being off), to round-off; and for t ≫ τ the crank's speed
    /// is the ideal motor's τ later (the lag's impulse deficit is c·τ):
    /// ω_lag(t) = ω_ideal(t − τ) to 2 % of their difference at equal t
    /// (what is left: the inertia's change with φ and the rod's ringing).
    #[test]
    fn the_motor_lag_delays_the_crank_by_its_time_constant() {
        let tau = 2e-3;
        let cfg = rig_with(|r| {
            r.actuator = RawActuator {
                time_constant: tau,
                ..RawActuator::default()
            }
        });
        let mut sim = plant(FormulationKind::Ked);
        let mut rig = Rig::new(&cfg, &sim, 1e-3);
        let dt = sim.dt();
        let mut lagged = Vec::new();
        for k in 1..=3000u64 {
            let st = rig.advance(&mut sim, 1, 0.5).unwrap();
            let want = 0.5 * (1.0 - (-(k as f64) * dt / tau).exp());
            assert!((st.torque - want).abs() < 1e-14, "step {k}");
            lagged.push(st.omega);
        }
        let mut ideal = plant(FormulationKind::Ked);
        let mut free = Vec::new();
        for _ in 0..3000 {
            free.push(ideal.step(0.5).unwrap().omega);
        }
        let lag_steps = (tau / dt).round() as usize;
        let k = 2999;
        let shifted = free[k - lag_steps];
        let gap = free[k] - lagged[k];
        assert!(gap > 0.0);
        assert!(
            (lagged[k] - shifted).abs() < 0.02 * gap,
            "lagged {} shifted {} gap {gap}",
            lagged[k],
            shifted
        );
    }

    /// The same seed gives the same readings, another seed others; the
    /// gauge's stream does not change the encoder's.
    #[test]
    fn a_seed_fixes_every_reading() {
        let noisy = |seed, gauge| {
            rig_with(|r| {
                r.seed = seed;
                r.encoder = EncoderConfig {
                    counts_per_rev: 4096,
                    noise_counts: 0.7,
                    ..EncoderConfig::default()
                };
                r.strain_gauge.enabled = gauge;
                r.strain_gauge.noise = 1e-3;
            })
        };
        let run = |cfg: &RigConfig| {
            let mut sim = plant(FormulationKind::Coupled);
            let mut rig = Rig::new(cfg, &sim, 1e-3);
            (0..50)
                .map(|_| {
                    let st = rig.advance(&mut sim, 100, 0.2).unwrap().clone();
                    *rig.measure(&st)
                })
                .collect::<Vec<_>>()
        };
        let a = run(&noisy(5, true));
        assert_eq!(a, run(&noisy(5, true)));
        assert_ne!(a, run(&noisy(6, true)));
        let counts = |m: &[Measurement]| {
            m.iter()
                .map(|x| x.encoder.unwrap().count)
                .collect::<Vec<_>>()
        };
        assert_eq!(counts(&a), counts(&run(&noisy(5, false))));
    }

    /// A scheduled dropout over [0.01, 0.02) s of 1-ms ticks: no encoder
    /// reading for the ticks that start in it (their measurements stamped
    /// 0.011 … 0.020 s), the gauge still read; one start and one end event.
    #[test]
    fn a_dropout_publishes_no_encoder_reading() {
        let cfg = rig_with(|r| {
            r.strain_gauge.enabled = true;
            r.faults = vec![faults::RawFault {
                at: 0.01,
                duration: Some(0.01),
                channel: Channel::Encoder,
                kind: Kind::Dropout,
                value: None,
            }];
        });
        let mut sim = plant(FormulationKind::Coupled);
        let mut rig = Rig::new(&cfg, &sim, 1e-3);
        let mut missing = Vec::new();
        let mut events = 0;
        for k in 1..=30 {
            let st = rig.advance(&mut sim, 100, 0.1).unwrap();
            events += rig.events().len();
            let m = rig.measure(st);
            assert!(m.gauge.is_some());
            if m.encoder.is_none() {
                missing.push(k);
            }
        }
        assert_eq!(missing, (11..=20).collect::<Vec<_>>());
        assert_eq!(events, 2);
    }

    /// The gauge reads the midspan's outer-fibre bending strain within
    /// half a count (noise-free), while the rod rings under a torque.
    #[test]
    fn the_gauge_reads_the_midspan_bending_strain() {
        let cfg = rig_with(|r| r.strain_gauge.enabled = true);
        let mut sim = plant(FormulationKind::Coupled);
        let mut rig = Rig::new(&cfg, &sim, 1e-3);
        let per = rig.strain_per_count().unwrap();
        let strength = Strength::new(sim.config(), sim.node_info());
        let mut peak: f64 = 0.0;
        for _ in 0..100 {
            let st = rig.advance(&mut sim, 100, 1.0).unwrap().clone();
            let m = *rig.measure(&st);
            let eps = strength
                .bending_strain(&st, Link::Rod, 0.5 * sim.config().rod.length)
                .unwrap();
            let g = m.gauge.unwrap();
            assert!((g.strain - eps).abs() <= 0.5 * per * (1.0 + 1e-9));
            peak = peak.max(eps.abs());
        }
        // The reading moved many counts: the check above is not of zeros.
        assert!(peak > 20.0 * per, "peak {peak}");
        let _ = ActuatorConfig::default();
    }
}
