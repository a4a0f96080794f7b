//! The crank shaft's incremental encoder and the drive's velocity estimate.
//!
//! With N counts per revolution (4× the line count of a quadrature
//! encoder) and the index at φ₀, the count at a true angle φ (unwrapped)
//! is
//!
//! ```text
//! c = ⌊(φ − φ₀)/Δ + σ·n⌋,    Δ = 2π/N,    n ~ N(0, 1),
//! ```
//!
//! the noise σ in counts (jitter of the edges, added before the count is
//! taken), and the position read is φ₀ + c·Δ: a grid of step Δ through
//! the index. N = 0 is an ideal encoder (the true φ). The reading
//! published at tick k was sampled at tick k − d (a transport delay of d
//! ticks; before k reaches d, the first sample).
//!
//! The velocity is either the model's (ideal, delayed as the position) or
//! what a drive estimates from counts, the difference over the tick T,
//!
//! ```text
//! ω̂_k = (c_k − c_{k−1})·Δ / T,
//! ```
//!
//! zero or one count per tick at low speed; optionally low-passed by a
//! first-order filter of corner f_c, y_k = y_{k−1} + a (ω̂_k − y_{k−1}),
//! a = 1 − e^(−2π f_c T) (the exact discretisation for a held input).

use std::f64::consts::TAU;

use super::config::{EncoderConfig, VelocityMode};
use super::faults::{Effects, MAX_EXTRA_DELAY};
use super::rng::{Noise, Stream};

/// A reading of the encoder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderReading {
    /// The crank position published, rad.
    pub position: f64,
    /// The crank velocity published, rad/s.
    pub velocity: f64,
    /// The count (0 for an ideal encoder).
    pub count: i64,
}

/// One sample, as the history keeps it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sample {
    /// φ₀ + c·Δ (or the true φ, ideal).
    position: f64,
    /// The model's speed when sampled.
    omega: f64,
    /// c.
    count: f64,
}

/// The encoder and its velocity estimate (see the module documentation).
#[derive(Debug, Clone)]
pub struct Encoder {
    cfg: EncoderConfig,
    velocity: VelocityMode,
    /// Δ, rad (0: ideal).
    delta: f64,
    /// The tick T, s.
    period: f64,
    /// The filter's a (0: no filter).
    filter: f64,
    noise: Noise,
    /// The last samples, a ring: `ring[(head + i) % len]`.
    ring: Vec<Sample>,
    /// Where the newest sample is.
    newest: usize,
    /// Samples taken since the start (saturating at the ring's length).
    taken: usize,
    /// The delayed sample the last reading was made of.
    previous: Sample,
    /// The filter's output.
    filtered: f64,
}

impl Encoder {
    /// The encoder of `cfg` at a tick of `period` s, its velocity by
    /// `velocity` filtered at `filter_hz` (0: no filter), its noise the
    /// encoder stream of `seed`, first sampling the true angle `phi`.
    pub fn new(
        cfg: &EncoderConfig,
        velocity: VelocityMode,
        filter_hz: f64,
        period: f64,
        seed: u64,
        phi: f64,
        omega: f64,
    ) -> Self {
        let len = (cfg.delay_ticks + MAX_EXTRA_DELAY) as usize + 1;
        let mut e = Encoder {
            delta: if cfg.counts_per_rev > 0 {
                TAU / f64::from(cfg.counts_per_rev)
            } else {
                0.0
            },
            cfg: cfg.clone(),
            velocity,
            period,
            filter: if filter_hz > 0.0 {
                1.0 - (-TAU * filter_hz * period).exp()
            } else {
                0.0
            },
            noise: Noise::new(seed, Stream::Encoder),
            ring: vec![Sample::default(); len],
            newest: 0,
            taken: 0,
            previous: Sample::default(),
            filtered: 0.0,
        };
        e.reset(phi, omega);
        e
    }

    /// Back to the start, first sampling `phi`, `omega`.
    pub fn reset(&mut self, phi: f64, omega: f64) {
        self.noise.restart();
        self.taken = 0;
        self.newest = 0;
        let s = self.sample(phi, omega, 1.0);
        self.ring[0] = s;
        self.taken = 1;
        self.previous = s;
        self.filtered = match self.velocity {
            VelocityMode::Ideal => omega,
            VelocityMode::Difference => 0.0,
        };
    }

    /// The sample of a true angle and speed, the noise's σ times `noise`.
    fn sample(&mut self, phi: f64, omega: f64, noise: f64) -> Sample {
        let n = self.noise.normal();
        if self.delta == 0.0 {
            return Sample {
                position: phi,
                omega,
                count: 0.0,
            };
        }
        let count =
            ((phi - self.cfg.offset) / self.delta + self.cfg.noise_counts * noise * n).floor();
        Sample {
            position: self.cfg.offset + count * self.delta,
            omega,
            count,
        }
    }

    /// The tick's reading of the true `phi` and `omega` under `fx`.
    pub fn read(&mut self, phi: f64, omega: f64, fx: &Effects) -> EncoderReading {
        let len = self.ring.len();
        let fresh = self.sample(phi, omega, fx.encoder_noise);
        let s = if fx.encoder_stuck {
            self.ring[self.newest]
        } else {
            fresh
        };
        self.newest = (self.newest + 1) % len;
        self.ring[self.newest] = s;
        self.taken = (self.taken + 1).min(len);
        let d = (self.cfg.delay_ticks + fx.encoder_delay) as usize;
        let back = d.min(self.taken - 1);
        let delayed = self.ring[(self.newest + len - back) % len];
        let raw = match self.velocity {
            VelocityMode::Ideal => delayed.omega,
            VelocityMode::Difference if self.delta == 0.0 => {
                (delayed.position - self.previous.position) / self.period
            }
            VelocityMode::Difference => {
                (delayed.count - self.previous.count) * self.delta / self.period
            }
        };
        self.previous = delayed;
        let velocity = if self.filter > 0.0 {
            self.filtered += self.filter * (raw - self.filtered);
            self.filtered
        } else {
            raw
        };
        EncoderReading {
            position: delayed.position + fx.encoder_offset,
            velocity,
            count: delayed.count as i64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoder(cpr: u32, noise: f64, delay: u32, velocity: VelocityMode) -> Encoder {
        let cfg = EncoderConfig {
            counts_per_rev: cpr,
            offset: 0.01,
            noise_counts: noise,
            delay_ticks: delay,
        };
        Encoder::new(&cfg, velocity, 0.0, 1e-3, 3, 0.0, 0.0)
    }

    /// On a ramp φ = 0.3t (0.3 rad/s, 0.48 counts per 1-ms tick at 10 000
    /// counts per revolution): every position is on the grid through the
    /// index, it is the floor of the true angle's count d ticks back, and
    /// the velocity is the count difference over T: 0 or 0.628 rad/s.
    #[test]
    fn counts_are_the_floor_of_the_delayed_angle() {
        let d = 3;
        let mut e = encoder(10_000, 0.0, d, VelocityMode::Difference);
        let delta = TAU / 10_000.0;
        let phi = |k: u64| 0.3 * k as f64 * 1e-3;
        // The first sample, taken at construction (φ = 0).
        let mut last = (-0.01 / delta).floor();
        for k in 1..2000u64 {
            let r = e.read(phi(k), 0.3, &Effects::NONE);
            let sampled = k.saturating_sub(d as u64);
            let want = ((phi(sampled) - 0.01) / delta).floor();
            assert_eq!(r.count as f64, want, "tick {k}");
            let grid = (r.position - 0.01) / delta;
            assert!((grid - grid.round()).abs() < 1e-9, "off the grid at {k}");
            let v = r.velocity * 1e-3 / delta;
            assert!((v - v.round()).abs() < 1e-12 && (v == 0.0 || (v - 1.0).abs() < 1e-12));
            assert_eq!(r.velocity, (r.count as f64 - last) * delta / 1e-3);
            last = r.count as f64;
        }
    }

    /// The count noise: at rest mid-cell the count is ⌊x + σn⌋ with x the
    /// cell's fraction; over 10⁴ ticks at σ = 2 counts the counts' standard
    /// deviation is √(σ² + 1/12) (quantisation adds a uniform's variance)
    /// within 5 standard errors of a standard deviation (s/√(2n)).
    #[test]
    fn count_noise_has_its_standard_deviation() {
        let sigma = 2.0;
        let mut e = encoder(10_000, sigma, 0, VelocityMode::Ideal);
        let n = 10_000;
        let phi = 0.01 + 1234.37 * TAU / 10_000.0;
        let c: Vec<f64> = (0..n)
            .map(|_| e.read(phi, 0.0, &Effects::NONE).count as f64)
            .collect();
        let mean = c.iter().sum::<f64>() / n as f64;
        let sd = (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let want = (sigma * sigma + 1.0 / 12.0).sqrt();
        assert!(
            (sd - want).abs() < 5.0 * want / (2.0 * n as f64).sqrt(),
            "{sd} against {want}"
        );
        assert!(
            (mean - 1234.37 + 0.5).abs() < 5.0 * want / (n as f64).sqrt(),
            "mean {mean}"
        );
    }

    /// The noise fault scales σ: a factor 0 silences a noisy encoder (every
    /// count the floor of the true one), a factor 3 triples its spread
    /// (10⁴ counts at σ = 3 × 1: √(9 + 1/12) within 5 standard errors).
    #[test]
    fn the_noise_fault_scales_the_deviation() {
        let mut e = encoder(10_000, 1.0, 0, VelocityMode::Ideal);
        let delta = TAU / 10_000.0;
        let phi = 0.01 + 777.25 * delta;
        let quiet = Effects {
            encoder_noise: 0.0,
            ..Effects::NONE
        };
        for _ in 0..100 {
            assert_eq!(e.read(phi, 0.0, &quiet).count, 777);
        }
        let loud = Effects {
            encoder_noise: 3.0,
            ..Effects::NONE
        };
        let n = 10_000;
        let c: Vec<f64> = (0..n)
            .map(|_| e.read(phi, 0.0, &loud).count as f64)
            .collect();
        let mean = c.iter().sum::<f64>() / n as f64;
        let sd = (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let want = (9.0f64 + 1.0 / 12.0).sqrt();
        assert!(
            (sd - want).abs() < 5.0 * want / (2.0 * n as f64).sqrt(),
            "{sd} against {want}"
        );
    }

    /// Ideal (0 counts) and undelayed: the true values, to the bit.
    #[test]
    fn an_ideal_encoder_reads_the_model() {
        let mut e = encoder(0, 5.0, 0, VelocityMode::Ideal);
        let r = e.read(1.2345678901234567, -3.25, &Effects::NONE);
        assert_eq!((r.position, r.velocity), (1.2345678901234567, -3.25));
    }

    /// Stuck holds the count (the difference velocity drops to 0); an
    /// offset fault shifts the position; extra delay reads further back.
    #[test]
    fn faults_shape_the_reading() {
        let mut e = encoder(1000, 0.0, 0, VelocityMode::Difference);
        let stuck = Effects {
            encoder_stuck: true,
            ..Effects::NONE
        };
        let a = e.read(1.0, 0.0, &Effects::NONE);
        let b = e.read(2.0, 0.0, &stuck);
        assert_eq!(b.count, a.count);
        assert_eq!(b.velocity, 0.0);
        let off = Effects {
            encoder_offset: 0.5,
            ..Effects::NONE
        };
        let c = e.read(3.0, 0.0, &off);
        let c0 = e.read(3.0, 0.0, &Effects::NONE);
        assert_eq!(c.position - 0.5, c0.position);
        let late = Effects {
            encoder_delay: 2,
            ..Effects::NONE
        };
        let d = e.read(4.0, 0.0, &late);
        // Two ticks back: the sample of 3.0.
        assert_eq!(d.count, c0.count);
    }

    /// The filter's step response: after k ticks 1 − (1 − a)^k, a = 1 −
    /// e^(−2π f T), i.e. 1 − e^(−2π f kT) to round-off.
    #[test]
    fn the_filter_is_first_order() {
        let cfg = EncoderConfig::default();
        let mut e = Encoder::new(&cfg, VelocityMode::Ideal, 50.0, 1e-3, 0, 0.0, 0.0);
        for k in 1..=100 {
            let r = e.read(0.0, 1.0, &Effects::NONE);
            let want = 1.0 - (-TAU * 50.0 * k as f64 * 1e-3).exp();
            assert!((r.velocity - want).abs() < 1e-13, "tick {k}");
        }
    }
}
