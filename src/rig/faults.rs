//! The rig's faults: what each one does to its channel, when it is
//! active, and the events of its start and end.
//!
//! A fault is active over the control ticks whose start time t satisfies
//! `at ≤ t < at + duration` (simulated time; each bound within half a
//! solver step, so that a fault at 0.5 s starts at the tick that starts at
//! 0.5 s whatever the round-off of k·Δt). A tick's measurement is taken at
//! its end, so a fault over [0.5, 0.7) s shapes the measurements stamped
//! 0.501 … 0.700 at a 1 kHz tick. Faults come from the config's schedule
//! or are injected while the rig runs, effective from the next tick;
//! [`Faults::clear`] ends every active one at the next tick.
//!
//! What each kind does (several at once combine: offsets, delays and
//! drifts add, factors multiply):
//!
//! | channel | kind | value | effect |
//! |---|---|---|---|
//! | encoder | stuck | – | the count holds its last value |
//! | encoder | dropout | – | nothing is published (the count goes on) |
//! | encoder | offset | rad | added to the published position |
//! | encoder | noise | factor | the count noise's σ times the factor |
//! | encoder | delay | ticks | that many ticks' more delay |
//! | strain_gauge | saturated | sign | reads the positive (value ≥ 0) or negative rail |
//! | strain_gauge | drift | V/s | a ramp from the fault's start |
//! | strain_gauge | disconnected | – | the excitation is lost: the bridge gives 0 V |
//! | actuator | off | – | the motor gives 0 N·m (friction still acts) |
//! | actuator | stuck | – | the motor holds its torque |
//! | actuator | derated | factor in [0, 1] | the torque limit times the factor |

use serde::{Deserialize, Serialize};

/// The most extra delay a fault may add, ticks (the encoder's history is
/// allocated for it once).
pub const MAX_EXTRA_DELAY: u32 = 1000;

/// The most faults active or pending at once (room allocated once).
pub const MAX_FAULTS: usize = 64;

/// An instrument of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// The crank shaft's encoder.
    Encoder,
    /// The rod's midspan strain gauge.
    StrainGauge,
    /// The motor.
    Actuator,
}

impl Channel {
    /// The name used in configs, services and diagnostics.
    pub fn as_str(self) -> &'static str {
        match self {
            Channel::Encoder => "encoder",
            Channel::StrainGauge => "strain_gauge",
            Channel::Actuator => "actuator",
        }
    }

    /// The channel named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        [Channel::Encoder, Channel::StrainGauge, Channel::Actuator]
            .into_iter()
            .find(|c| c.as_str() == s)
    }

    /// The channel named `s`, or why not.
    ///
    /// # Errors
    /// [`FaultError`] naming the field `channel`.
    pub fn named(s: &str) -> Result<Self, FaultError> {
        Channel::parse(s).ok_or_else(|| {
            refuse(
                "channel",
                format!("{s:?}"),
                "must be encoder, strain_gauge or actuator",
            )
        })
    }
}

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Encoder or actuator: holds its last value.
    Stuck,
    /// Encoder: nothing published.
    Dropout,
    /// Encoder: an offset, rad.
    Offset,
    /// Encoder: the noise times a factor.
    Noise,
    /// Encoder: extra ticks of delay.
    Delay,
    /// Strain gauge: reads a rail.
    Saturated,
    /// Strain gauge: a ramp, V/s.
    Drift,
    /// Strain gauge: no excitation.
    Disconnected,
    /// Actuator: no torque.
    Off,
    /// Actuator: a reduced limit.
    Derated,
}

const KINDS: [Kind; 10] = [
    Kind::Stuck,
    Kind::Dropout,
    Kind::Offset,
    Kind::Noise,
    Kind::Delay,
    Kind::Saturated,
    Kind::Drift,
    Kind::Disconnected,
    Kind::Off,
    Kind::Derated,
];

impl Kind {
    /// The name used in configs, services and diagnostics.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Stuck => "stuck",
            Kind::Dropout => "dropout",
            Kind::Offset => "offset",
            Kind::Noise => "noise",
            Kind::Delay => "delay",
            Kind::Saturated => "saturated",
            Kind::Drift => "drift",
            Kind::Disconnected => "disconnected",
            Kind::Off => "off",
            Kind::Derated => "derated",
        }
    }

    /// The kind named `s`.
    pub fn parse(s: &str) -> Option<Self> {
        KINDS.into_iter().find(|k| k.as_str() == s)
    }

    /// The kinds `channel` can have.
    pub fn of(channel: Channel) -> &'static [Kind] {
        match channel {
            Channel::Encoder => &[
                Kind::Stuck,
                Kind::Dropout,
                Kind::Offset,
                Kind::Noise,
                Kind::Delay,
            ],
            Channel::StrainGauge => &[Kind::Saturated, Kind::Drift, Kind::Disconnected],
            Channel::Actuator => &[Kind::Off, Kind::Stuck, Kind::Derated],
        }
    }

    /// Whether a request's value means something for the kind (the
    /// kinds of the table's value column, and `saturated`'s sign).
    pub fn takes_value(self) -> bool {
        self.value_rule().is_some() || self == Kind::Saturated
    }

    /// Whether the kind takes a value, and what it means.
    fn value_rule(self) -> Option<&'static str> {
        match self {
            Kind::Offset => Some("an offset in rad"),
            Kind::Noise => Some("a factor >= 0"),
            Kind::Delay => Some("a whole number of ticks, 0 to 1000"),
            Kind::Drift => Some("a drift rate in V/s"),
            Kind::Derated => Some("a factor from 0 to 1"),
            _ => None,
        }
    }
}

/// A fault as written in a config or a request, unchecked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawFault {
    /// Start, s of simulated time (for an injected fault: ignored, the
    /// next tick).
    #[serde(default)]
    pub at: f64,
    /// How long, s; absent: until cleared.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration: Option<f64>,
    /// The instrument.
    pub channel: Channel,
    /// What goes wrong.
    pub kind: Kind,
    /// The kind's value (see the module documentation); absent for the
    /// kinds that take none, and for `saturated` (the positive rail).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
}

/// Why a fault was refused: the field and the rule.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field} {value}: {rule}")]
pub struct FaultError {
    /// The field at fault (`channel`, `kind`, `at`, `duration`, `value`).
    pub field: &'static str,
    /// Its value.
    pub value: String,
    /// What it must be.
    pub rule: String,
}

fn refuse(field: &'static str, value: impl ToString, rule: impl Into<String>) -> FaultError {
    FaultError {
        field,
        value: value.to_string(),
        rule: rule.into(),
    }
}

/// A checked fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// The instrument.
    pub channel: Channel,
    /// What goes wrong.
    pub kind: Kind,
    /// Start, s.
    pub at: f64,
    /// How long, s (infinite: until cleared).
    pub duration: f64,
    /// The kind's value (0 for the kinds that take none; the rail's sign
    /// for `saturated`).
    pub value: f64,
}

impl Fault {
    /// Checks a fault from its parts (as a service request gives them).
    ///
    /// # Errors
    /// [`FaultError`] naming the first field at fault: an unknown channel
    /// or kind, a kind the channel cannot have, a start or duration that
    /// is negative or not a number, a value out of its kind's range.
    pub fn new(
        channel: &str,
        kind: &str,
        at: f64,
        duration: Option<f64>,
        value: Option<f64>,
    ) -> Result<Self, FaultError> {
        let c = Channel::named(channel)?;
        let k = Kind::parse(kind).ok_or_else(|| {
            refuse(
                "kind",
                format!("{kind:?}"),
                format!("must be one of {}", names(Kind::of(c))),
            )
        })?;
        Fault::checked(&RawFault {
            at,
            duration,
            channel: c,
            kind: k,
            value,
        })
    }

    /// Checks a [`RawFault`].
    ///
    /// # Errors
    /// As [`Fault::new`].
    pub fn checked(r: &RawFault) -> Result<Self, FaultError> {
        if !Kind::of(r.channel).contains(&r.kind) {
            return Err(refuse(
                "kind",
                r.kind.as_str(),
                format!(
                    "is not a fault of the {}, whose kinds are {}",
                    r.channel.as_str(),
                    names(Kind::of(r.channel))
                ),
            ));
        }
        if !(r.at.is_finite() && r.at >= 0.0) {
            return Err(refuse("at", r.at, "must be a time >= 0 s"));
        }
        let duration = match r.duration {
            None => f64::INFINITY,
            Some(d) if d.is_finite() && d > 0.0 => d,
            Some(d) => {
                return Err(refuse(
                    "duration",
                    d,
                    "must be a positive time in s (leave it out: until cleared)",
                ))
            }
        };
        if let Some(v) = r.value.filter(|v| v.is_nan()) {
            return Err(refuse("value", v, "must be a number"));
        }
        let value = match (r.kind.value_rule(), r.value) {
            (None, None) => 0.0,
            (None, Some(v)) if r.kind == Kind::Saturated && v.is_finite() => {
                if v < 0.0 {
                    -1.0
                } else {
                    1.0
                }
            }
            (None, Some(v)) => {
                return Err(refuse(
                    "value",
                    v,
                    format!("a {} fault takes no value", r.kind.as_str()),
                ))
            }
            (Some(rule), None) => {
                return Err(refuse(
                    "value",
                    "(none)",
                    format!("a {} fault needs {rule}", r.kind.as_str()),
                ))
            }
            (Some(rule), Some(v)) => {
                let ok = v.is_finite()
                    && match r.kind {
                        Kind::Noise => v >= 0.0,
                        Kind::Delay => {
                            v >= 0.0 && v <= f64::from(MAX_EXTRA_DELAY) && v.fract() == 0.0
                        }
                        Kind::Derated => (0.0..=1.0).contains(&v),
                        _ => true,
                    };
                if !ok {
                    return Err(refuse(
                        "value",
                        v,
                        format!("a {} fault needs {rule}", r.kind.as_str()),
                    ));
                }
                v
            }
        };
        Ok(Fault {
            channel: r.channel,
            kind: r.kind,
            at: r.at,
            duration,
            value,
        })
    }

    /// `channel kind` (with its value, if it has one), as diagnostics name it.
    pub fn name(&self) -> String {
        match self.kind.value_rule() {
            Some(_) => format!(
                "{} {} {}",
                self.channel.as_str(),
                self.kind.as_str(),
                self.value
            ),
            None => format!("{} {}", self.channel.as_str(), self.kind.as_str()),
        }
    }
}

fn names(kinds: &[Kind]) -> String {
    kinds
        .iter()
        .map(|k| k.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Where a fault came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The config's `rig.faults`.
    Schedule,
    /// Injected while running.
    Injected,
}

/// A fault's start or end, at the start of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultEvent {
    /// The fault.
    pub fault: Fault,
    /// Where it came from.
    pub origin: Origin,
    /// Started (true) or ended.
    pub started: bool,
    /// Ended by a clear (not by its duration).
    pub cleared: bool,
    /// The solver step the tick starts at.
    pub step: u64,
    /// Its simulated time, s.
    pub time: f64,
}

/// What the active faults do, per channel, for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects {
    /// Encoder: the count holds.
    pub encoder_stuck: bool,
    /// Encoder: nothing published.
    pub encoder_dropout: bool,
    /// Encoder: added to the position, rad.
    pub encoder_offset: f64,
    /// Encoder: the noise's factor.
    pub encoder_noise: f64,
    /// Encoder: extra delay, ticks.
    pub encoder_delay: u32,
    /// Strain gauge: reads this rail's sign (0: no).
    pub gauge_rail: f64,
    /// Strain gauge: the drifts' voltage at the tick's end, V.
    pub gauge_drift: f64,
    /// Strain gauge: no excitation.
    pub gauge_disconnected: bool,
    /// Actuator: no torque.
    pub actuator_off: bool,
    /// Actuator: holds its torque.
    pub actuator_stuck: bool,
    /// Actuator: the limit's factor.
    pub actuator_derate: f64,
}

impl Effects {
    /// No fault.
    pub const NONE: Effects = Effects {
        encoder_stuck: false,
        encoder_dropout: false,
        encoder_offset: 0.0,
        encoder_noise: 1.0,
        encoder_delay: 0,
        gauge_rail: 0.0,
        gauge_drift: 0.0,
        gauge_disconnected: false,
        actuator_off: false,
        actuator_stuck: false,
        actuator_derate: 1.0,
    };
}

/// One fault the rig knows of, scheduled or injected.
#[derive(Debug, Clone, Copy)]
struct Entry {
    fault: Fault,
    origin: Origin,
    active: bool,
}

/// The rig's faults: the schedule, the injected ones, and what is active.
#[derive(Debug, Clone)]
pub struct Faults {
    schedule: Vec<Fault>,
    entries: Vec<Entry>,
    /// Injected, to start at the next tick.
    pending: Vec<Fault>,
    /// Channels to clear at the next tick (by `Channel as usize`).
    clear: [bool; 3],
    events: Vec<FaultEvent>,
    effects: Effects,
    half_step: f64,
}

/// Why an injection was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{MAX_FAULTS} faults are active or pending already; clear some first")]
pub struct TooManyFaults;

impl Faults {
    /// The faults of a schedule, for a solver step `dt`.
    pub fn new(schedule: &[Fault], dt: f64) -> Self {
        let mut f = Faults {
            schedule: schedule.to_vec(),
            entries: Vec::with_capacity(MAX_FAULTS + schedule.len()),
            pending: Vec::with_capacity(MAX_FAULTS),
            clear: [false; 3],
            events: Vec::with_capacity(2 * (MAX_FAULTS + schedule.len())),
            effects: Effects::NONE,
            half_step: 0.5 * dt,
        };
        f.reset();
        f
    }

    /// Back to the schedule alone, nothing active.
    pub fn reset(&mut self) {
        self.entries.clear();
        self.entries
            .extend(self.schedule.iter().map(|&fault| Entry {
                fault,
                origin: Origin::Schedule,
                active: false,
            }));
        self.pending.clear();
        self.clear = [false; 3];
        self.events.clear();
        self.effects = Effects::NONE;
    }

    /// Injects `fault`, to start at the next tick (its `at` is set then).
    ///
    /// # Errors
    /// [`TooManyFaults`] when the room is full.
    pub fn inject(&mut self, fault: Fault) -> Result<(), TooManyFaults> {
        let injected = self
            .entries
            .iter()
            .filter(|e| e.origin == Origin::Injected)
            .count();
        if injected + self.pending.len() >= MAX_FAULTS {
            return Err(TooManyFaults);
        }
        self.pending.push(fault);
        Ok(())
    }

    /// Ends every active fault of `channel` (of every channel: `None`),
    /// and drops its pending ones, at the next tick (scheduled faults
    /// still to come will start as planned).
    pub fn clear(&mut self, channel: Option<Channel>) {
        let hit = |c: Channel| channel.is_none_or(|x| x == c);
        self.pending.retain(|f| !hit(f.channel));
        for c in [Channel::Encoder, Channel::StrainGauge, Channel::Actuator] {
            if hit(c) {
                self.clear[c as usize] = true;
            }
        }
    }

    /// Starts the tick at solver `step`, simulated time `time`: applies a
    /// clear and the pending injections, starts and ends faults, and sets
    /// [`Faults::effects`] and [`Faults::events`]. `end` is the tick's end
    /// time (the drifts' voltage is theirs there).
    pub fn begin_tick(&mut self, step: u64, time: f64, end: f64) {
        self.events.clear();
        let h = self.half_step;
        let clear = std::mem::take(&mut self.clear);
        if clear.contains(&true) {
            for e in self
                .entries
                .iter_mut()
                .filter(|e| e.active && clear[e.fault.channel as usize])
            {
                e.active = false;
                self.events.push(FaultEvent {
                    fault: e.fault,
                    origin: e.origin,
                    started: false,
                    cleared: true,
                    step,
                    time,
                });
                // A cleared scheduled fault does not come back.
                e.fault.duration = -1.0;
            }
            self.entries
                .retain(|e| e.origin == Origin::Schedule || e.active);
        }
        for mut f in self.pending.drain(..) {
            f.at = time;
            self.entries.push(Entry {
                fault: f,
                origin: Origin::Injected,
                active: false,
            });
        }
        let mut fx = Effects::NONE;
        for e in &mut self.entries {
            let f = &e.fault;
            let now = time >= f.at - h && time < f.at + f.duration - h;
            if now != e.active {
                e.active = now;
                self.events.push(FaultEvent {
                    fault: *f,
                    origin: e.origin,
                    started: now,
                    cleared: false,
                    step,
                    time,
                });
            }
            if !now {
                continue;
            }
            match (f.channel, f.kind) {
                (Channel::Encoder, Kind::Stuck) => fx.encoder_stuck = true,
                (Channel::Encoder, Kind::Dropout) => fx.encoder_dropout = true,
                (Channel::Encoder, Kind::Offset) => fx.encoder_offset += f.value,
                (Channel::Encoder, Kind::Noise) => fx.encoder_noise *= f.value,
                (Channel::Encoder, Kind::Delay) => fx.encoder_delay += f.value as u32,
                (Channel::StrainGauge, Kind::Saturated) => fx.gauge_rail = f.value,
                (Channel::StrainGauge, Kind::Drift) => fx.gauge_drift += f.value * (end - f.at),
                (Channel::StrainGauge, Kind::Disconnected) => fx.gauge_disconnected = true,
                (Channel::Actuator, Kind::Off) => fx.actuator_off = true,
                (Channel::Actuator, Kind::Stuck) => fx.actuator_stuck = true,
                (Channel::Actuator, Kind::Derated) => fx.actuator_derate *= f.value,
                _ => {}
            }
        }
        // Injected faults that have ended are forgotten.
        self.entries
            .retain(|e| e.origin == Origin::Schedule || e.active);
        fx.encoder_delay = fx.encoder_delay.min(MAX_EXTRA_DELAY);
        self.effects = fx;
    }

    /// What the active faults do in this tick.
    pub fn effects(&self) -> &Effects {
        &self.effects
    }

    /// The faults that started or ended at this tick's start.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// The faults active in this tick.
    pub fn active(&self) -> impl Iterator<Item = (&Fault, Origin)> {
        self.entries
            .iter()
            .filter(|e| e.active)
            .map(|e| (&e.fault, e.origin))
    }

    /// Whether any fault is scheduled, active or pending (if none, the
    /// actuator has nothing to do but what its settings say).
    pub fn any(&self) -> bool {
        !self.entries.is_empty() || !self.pending.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(channel: Channel, kind: Kind, value: Option<f64>) -> RawFault {
        RawFault {
            at: 0.5,
            duration: Some(0.2),
            channel,
            kind,
            value,
        }
    }

    /// Each bad field is named, and nothing else is refused.
    #[test]
    fn bad_faults_name_their_field() {
        let field = |r: Result<Fault, FaultError>| r.unwrap_err().field;
        assert_eq!(
            field(Fault::new("encoders", "stuck", 0.0, None, None)),
            "channel"
        );
        assert_eq!(
            field(Fault::new("encoder", "jammed", 0.0, None, None)),
            "kind"
        );
        assert_eq!(field(Fault::new("encoder", "off", 0.0, None, None)), "kind");
        assert_eq!(
            field(Fault::new("encoder", "stuck", 0.0, Some(-1.0), None)),
            "duration"
        );
        assert_eq!(
            field(Fault::new("encoder", "stuck", 0.0, Some(f64::NAN), None)),
            "duration"
        );
        assert_eq!(
            field(Fault::new("encoder", "stuck", f64::NAN, None, None)),
            "at"
        );
        assert_eq!(
            field(Fault::new("encoder", "offset", 0.0, None, None)),
            "value"
        );
        assert_eq!(
            field(Fault::new("encoder", "delay", 0.0, None, Some(2.5))),
            "value"
        );
        assert_eq!(
            field(Fault::new("actuator", "derated", 0.0, None, Some(1.5))),
            "value"
        );
        assert_eq!(
            field(Fault::new("encoder", "noise", 0.0, None, Some(f64::NAN))),
            "value"
        );
        let e = Fault::new("encoder", "jammed", 0.0, None, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "kind \"jammed\": must be one of stuck, dropout, offset, noise, delay"
        );
        for c in [Channel::Encoder, Channel::StrainGauge, Channel::Actuator] {
            for &k in Kind::of(c) {
                let value = k
                    .value_rule()
                    .map(|_| 0.5)
                    .or(Some(-1.0).filter(|_| k == Kind::Saturated));
                let v = if k == Kind::Delay { Some(3.0) } else { value };
                assert!(Fault::checked(&raw(c, k, v)).is_ok(), "{c:?} {k:?}");
            }
        }
    }

    /// A fault over [0.5, 0.7) s at 1 ms ticks of 100 steps of 10 µs (the
    /// tick times k·100·Δt, with their round-off): active at the ticks
    /// that start at 0.500 … 0.699, with one start and one end event.
    #[test]
    fn a_scheduled_fault_covers_its_interval_of_ticks() {
        let dt = 1e-5;
        let f = Fault::checked(&raw(Channel::Encoder, Kind::Stuck, None)).unwrap();
        let mut faults = Faults::new(&[f], dt);
        let mut active = Vec::new();
        let mut events = Vec::new();
        for k in 0..1000u64 {
            let step = 100 * k;
            let t = step as f64 * dt;
            faults.begin_tick(step, t, t + 100.0 * dt);
            if faults.effects().encoder_stuck {
                active.push(k);
            }
            events.extend(faults.events().iter().map(|e| (k, e.started)));
        }
        assert_eq!(active, (500..700).collect::<Vec<_>>());
        assert_eq!(events, vec![(500, true), (700, false)]);
    }

    /// An injected fault starts at the next tick and lasts its duration; a
    /// clear ends it (and a scheduled one) at once, and a cleared
    /// scheduled fault does not come back.
    #[test]
    fn injections_and_clears_take_effect_at_the_next_tick() {
        let dt = 1e-3;
        let sched = Fault {
            at: 0.0,
            duration: f64::INFINITY,
            ..Fault::checked(&raw(Channel::Actuator, Kind::Off, None)).unwrap()
        };
        let mut faults = Faults::new(&[sched], dt);
        faults.begin_tick(0, 0.0, dt);
        assert!(faults.effects().actuator_off);
        let inj = Fault::new("actuator", "derated", 0.0, Some(0.003), Some(0.5)).unwrap();
        faults.inject(inj).unwrap();
        let mut derate = Vec::new();
        for k in 1..6u64 {
            let t = k as f64 * dt;
            faults.begin_tick(k, t, t + dt);
            derate.push(faults.effects().actuator_derate);
        }
        // Ticks 1, 2, 3 (t < 0.001 + 0.003 − half a step), then not.
        assert_eq!(derate, vec![0.5, 0.5, 0.5, 1.0, 1.0]);
        // Clearing another channel leaves it; clearing its own ends it.
        faults.clear(Some(Channel::Encoder));
        faults.begin_tick(6, 0.006, 0.007);
        assert!(faults.effects().actuator_off);
        faults.clear(None);
        faults.begin_tick(6, 0.006, 0.007);
        assert!(!faults.effects().actuator_off);
        assert_eq!(faults.events().len(), 1);
        assert!(faults.events()[0].cleared);
        faults.begin_tick(7, 0.007, 0.008);
        assert!(!faults.effects().actuator_off);
        assert!(faults.events().is_empty());
    }
}
