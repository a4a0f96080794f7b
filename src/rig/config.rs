//! The rig's keys (`rig:` in a parameter file), parsed and checked once.
//! Every key is optional; absent, an instrument is ideal, and a rig of
//! ideal instruments publishes what the model computes, bit for bit.

use serde::{Deserialize, Serialize};

use super::faults::{Fault, RawFault};
use crate::model::InvalidConfig;

/// How joint_states' crank velocity is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocityMode {
    /// The model's speed (delayed as the position).
    #[default]
    Ideal,
    /// The count difference over the tick, as a drive estimates it.
    Difference,
}

/// `rig.encoder`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Counts per revolution (4× the lines of a quadrature encoder); 0:
    /// ideal.
    pub counts_per_rev: u32,
    /// The index position, rad.
    pub offset: f64,
    /// Standard deviation of the count noise, counts, before quantisation.
    pub noise_counts: f64,
    /// Transport delay, ticks.
    pub delay_ticks: u32,
}

/// `rig.actuator`, as written: a limit of 0 is none.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawActuator {
    /// Current loop time constant, s (0: ideal).
    pub time_constant: f64,
    /// Torque limit, N·m (0: none).
    pub torque_limit: f64,
    /// Back-EMF no-load speed, rad/s (0: none).
    pub no_load_speed: f64,
    /// Coulomb friction, N·m.
    pub friction_coulomb: f64,
    /// Viscous friction, N·m·s/rad.
    pub friction_viscous: f64,
}

/// The checked motor: absent limits are infinite.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorConfig {
    /// s (0: no lag).
    pub time_constant: f64,
    /// N·m (infinite: none).
    pub torque_limit: f64,
    /// rad/s (infinite: none).
    pub no_load_speed: f64,
    /// N·m.
    pub friction_coulomb: f64,
    /// N·m·s/rad.
    pub friction_viscous: f64,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        ActuatorConfig {
            time_constant: 0.0,
            torque_limit: f64::INFINITY,
            no_load_speed: f64::INFINITY,
            friction_coulomb: 0.0,
            friction_viscous: 0.0,
        }
    }
}

impl ActuatorConfig {
    /// The command acts at once and exactly.
    pub fn is_ideal(&self) -> bool {
        *self == ActuatorConfig::default()
    }
}

/// `rig.strain_gauge`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StrainGaugeConfig {
    /// Whether the gauge is fitted (and `strain_gauge` published).
    pub enabled: bool,
    /// Bridge excitation, V.
    pub excitation: f64,
    /// Gauge factor.
    pub gauge_factor: f64,
    /// Amplifier gain.
    pub gain: f64,
    /// ADC resolution, bits (2 to 24).
    pub bits: u32,
    /// ADC input range, ± V.
    pub range: f64,
    /// Noise at the ADC input, V (standard deviation).
    pub noise: f64,
    /// Zero drift at the ADC input, V/s.
    pub drift: f64,
}

impl Default for StrainGaugeConfig {
    /// A 120 Ω foil gauge at GF 2.0 in a quarter bridge at 5 V, an
    /// amplifier of gain 1000 and a 16-bit ADC over ±10 V: 0.12 µε per
    /// count, ±4000 µε of range (just beyond 6061-T6's yield strain,
    /// 3890 µε). Noise and drift off.
    fn default() -> Self {
        StrainGaugeConfig {
            enabled: false,
            excitation: 5.0,
            gauge_factor: 2.0,
            gain: 1000.0,
            bits: 16,
            range: 10.0,
            noise: 0.0,
            drift: 0.0,
        }
    }
}

/// The `rig:` keys as written, unchecked.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawRig {
    /// The seed of every random channel.
    pub seed: u64,
    /// The crank encoder.
    pub encoder: EncoderConfig,
    /// How the velocity is obtained.
    pub velocity: VelocityMode,
    /// A first-order filter on the velocity, Hz (0: none).
    pub velocity_filter_hz: f64,
    /// The motor.
    pub actuator: RawActuator,
    /// The rod's midspan strain gauge.
    pub strain_gauge: StrainGaugeConfig,
    /// Scheduled faults.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<RawFault>,
}

/// A checked [`RawRig`].
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    raw: RawRig,
    /// The motor, limits resolved.
    pub actuator: ActuatorConfig,
    /// The schedule, checked.
    pub faults: Vec<Fault>,
}

impl Default for RigConfig {
    fn default() -> Self {
        RigConfig::try_from(RawRig::default()).expect("the default rig is ideal and valid")
    }
}

impl std::ops::Deref for RigConfig {
    type Target = RawRig;
    fn deref(&self) -> &RawRig {
        &self.raw
    }
}

fn finite(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(InvalidConfig::new(key, v, "must be a finite number"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if finite(key, v)? >= 0.0 {
        Ok(v)
    } else {
        Err(InvalidConfig::new(key, v, "must be zero or positive"))
    }
}

fn positive(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    if finite(key, v)? > 0.0 {
        Ok(v)
    } else {
        Err(InvalidConfig::new(key, v, "must be positive"))
    }
}

/// 0 is none (infinite).
fn limit(key: &str, v: f64) -> Result<f64, InvalidConfig> {
    Ok(match non_negative(key, v)? {
        0.0 => f64::INFINITY,
        v => v,
    })
}

impl TryFrom<RawRig> for RigConfig {
    type Error = InvalidConfig;

    fn try_from(raw: RawRig) -> Result<Self, InvalidConfig> {
        let e = &raw.encoder;
        finite("rig.encoder.offset", e.offset)?;
        non_negative("rig.encoder.noise_counts", e.noise_counts)?;
        if e.delay_ticks > 10_000 {
            return Err(InvalidConfig::new(
                "rig.encoder.delay_ticks",
                e.delay_ticks,
                "must be at most 10000 ticks",
            ));
        }
        non_negative("rig.velocity_filter_hz", raw.velocity_filter_hz)?;
        let a = &raw.actuator;
        let actuator = ActuatorConfig {
            time_constant: non_negative("rig.actuator.time_constant", a.time_constant)?,
            torque_limit: limit("rig.actuator.torque_limit", a.torque_limit)?,
            no_load_speed: limit("rig.actuator.no_load_speed", a.no_load_speed)?,
            friction_coulomb: non_negative("rig.actuator.friction_coulomb", a.friction_coulomb)?,
            friction_viscous: non_negative("rig.actuator.friction_viscous", a.friction_viscous)?,
        };
        let g = &raw.strain_gauge;
        positive("rig.strain_gauge.excitation", g.excitation)?;
        positive("rig.strain_gauge.gauge_factor", g.gauge_factor)?;
        positive("rig.strain_gauge.gain", g.gain)?;
        positive("rig.strain_gauge.range", g.range)?;
        non_negative("rig.strain_gauge.noise", g.noise)?;
        finite("rig.strain_gauge.drift", g.drift)?;
        if !(2..=24).contains(&g.bits) {
            return Err(InvalidConfig::new(
                "rig.strain_gauge.bits",
                g.bits,
                "must be from 2 to 24",
            ));
        }
        let faults = raw
            .faults
            .iter()
            .enumerate()
            .map(|(i, f)| {
                Fault::checked(f).map_err(|e| {
                    InvalidConfig::new(&format!("rig.faults[{i}].{}", e.field), e.value, &e.rule)
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(RigConfig {
            raw,
            actuator,
            faults,
        })
    }
}

impl RigConfig {
    /// The keys as written.
    pub fn to_raw(&self) -> RawRig {
        self.raw.clone()
    }

    /// Whether every instrument is ideal and no fault is scheduled.
    pub fn is_ideal(&self) -> bool {
        self.encoder.counts_per_rev == 0
            && self.encoder.delay_ticks == 0
            && self.velocity == VelocityMode::Ideal
            && self.velocity_filter_hz == 0.0
            && self.actuator.is_ideal()
            && !self.strain_gauge.enabled
            && self.faults.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each bad key is named with its rule.
    #[test]
    fn bad_keys_are_named() {
        let key = |edit: fn(&mut RawRig)| {
            let mut r = RawRig::default();
            edit(&mut r);
            RigConfig::try_from(r).unwrap_err().key
        };
        assert_eq!(
            key(|r| r.encoder.noise_counts = -1.0),
            "rig.encoder.noise_counts"
        );
        assert_eq!(
            key(|r| r.actuator.time_constant = f64::NAN),
            "rig.actuator.time_constant"
        );
        assert_eq!(key(|r| r.strain_gauge.bits = 40), "rig.strain_gauge.bits");
        assert_eq!(key(|r| r.strain_gauge.gain = 0.0), "rig.strain_gauge.gain");
        assert_eq!(
            key(|r| r.faults.push(RawFault {
                at: 0.0,
                duration: Some(-0.1),
                channel: super::super::faults::Channel::Encoder,
                kind: super::super::faults::Kind::Stuck,
                value: None,
            })),
            "rig.faults[0].duration"
        );
        assert!(RigConfig::default().is_ideal());
    }
}
