//! The strain gauge at the rod's midspan, its bridge, amplifier and ADC.
//!
//! A foil gauge of gauge factor GF on the rod's outer fibre (bending
//! strain ε, `model::strength::Strength::bending_strain`) in a quarter
//! bridge of excitation V_ex gives, for small ε,
//!
//! ```text
//! V_b = V_ex · GF · ε / 4.
//! ```
//!
//! An amplifier of gain G feeds an ADC of b bits over ±R volts, with
//! noise σ (V, at the ADC input) and a drift of r V/s from the start:
//!
//! ```text
//! V = G·V_b + σ·n + r·t,    n ~ N(0, 1),
//! count = clamp(round(V / q), −2^(b−1), 2^(b−1) − 1),    q = R / 2^(b−1),
//! ```
//!
//! and what is published is the count, its voltage count·q and the
//! calibrated strain 4·count·q / (G·V_ex·GF). The calibrated strain is the
//! true one within q/2 of voltage (the ADC's rounding, q·2/(G·V_ex·GF) of
//! strain) plus the noise and drift, as long as V stays within ±R.

use super::config::StrainGaugeConfig;
use super::faults::Effects;
use super::rng::{Noise, Stream};

/// A reading of the gauge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaugeReading {
    /// The ADC count.
    pub raw: i32,
    /// Its voltage, V.
    pub voltage: f64,
    /// The calibrated strain.
    pub strain: f64,
}

/// The gauge chain (see the module documentation).
#[derive(Debug, Clone)]
pub struct StrainGauge {
    cfg: StrainGaugeConfig,
    /// q, V per count.
    lsb: f64,
    /// 2^(b−1).
    half: f64,
    /// V per unit strain at the ADC: G·V_ex·GF/4.
    sensitivity: f64,
    noise: Noise,
}

impl StrainGauge {
    /// The gauge of `cfg`, its noise the gauge stream of `seed`.
    pub fn new(cfg: &StrainGaugeConfig, seed: u64) -> Self {
        let half = f64::from(1u32 << (cfg.bits - 1));
        StrainGauge {
            lsb: cfg.range / half,
            half,
            sensitivity: cfg.gain * cfg.excitation * cfg.gauge_factor / 4.0,
            cfg: cfg.clone(),
            noise: Noise::new(seed, Stream::StrainGauge),
        }
    }

    /// Back to the start of the noise stream.
    pub fn reset(&mut self) {
        self.noise.restart();
    }

    /// The strain one count stands for.
    pub fn strain_per_count(&self) -> f64 {
        self.lsb / self.sensitivity
    }

    /// The reading of a true bending strain `strain` at time `time` (s).
    pub fn read(&mut self, strain: f64, time: f64, fx: &Effects) -> GaugeReading {
        let n = self.noise.normal();
        let bridge = if fx.gauge_disconnected {
            0.0
        } else {
            self.sensitivity * strain
        };
        let v = bridge + self.cfg.noise * n + self.cfg.drift * time + fx.gauge_drift;
        let count = if fx.gauge_rail > 0.0 {
            self.half - 1.0
        } else if fx.gauge_rail < 0.0 {
            -self.half
        } else {
            // A NaN (not possible for a finite state) reads the rail.
            let c = (v / self.lsb).round();
            if c.is_nan() {
                self.half - 1.0
            } else {
                c.clamp(-self.half, self.half - 1.0)
            }
        };
        let voltage = count * self.lsb;
        GaugeReading {
            raw: count as i32,
            voltage,
            strain: voltage / self.sensitivity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gain 200: 500 V at the ADC per unit strain.
    fn cfg() -> StrainGaugeConfig {
        StrainGaugeConfig {
            enabled: true,
            gain: 200.0,
            ..StrainGaugeConfig::default()
        }
    }

    /// Noise-free, the calibrated strain is the true one within half a
    /// count's strain over the ADC's range, and the count is the rounded
    /// bridge voltage; beyond the range it reads the rail.
    #[test]
    fn the_chain_calibrates_to_the_true_strain() {
        let mut g = StrainGauge::new(&cfg(), 0);
        let per = g.strain_per_count();
        // 10 V / 32768 over 200·5·2/4 = 500 V per strain: 0.61 µε a count.
        assert!((per - 10.0 / 32768.0 / 500.0).abs() < 1e-20);
        for i in -1000..=1000 {
            let eps = i as f64 * 1.9e-5;
            let r = g.read(eps, 0.0, &Effects::NONE);
            assert!((r.strain - eps).abs() <= 0.5 * per * (1.0 + 1e-12), "{eps}");
            assert_eq!(f64::from(r.raw), (500.0 * eps / (10.0 / 32768.0)).round());
        }
        assert_eq!(g.read(0.1, 0.0, &Effects::NONE).raw, 32767);
        assert_eq!(g.read(-0.1, 0.0, &Effects::NONE).raw, -32768);
    }

    /// Noise of σ volts: the counts' standard deviation over 10⁴ readings
    /// of a constant strain is σ/q within 5 standard errors (σ/√(2n)),
    /// σ = 5 mV being 16 counts (rounding adds 1/12 of a count², 0.03 %).
    #[test]
    fn voltage_noise_has_its_standard_deviation() {
        let mut c = cfg();
        c.noise = 5e-3;
        let mut g = StrainGauge::new(&c, 42);
        let n = 10_000;
        let x: Vec<f64> = (0..n)
            .map(|_| f64::from(g.read(1e-3, 0.0, &Effects::NONE).raw))
            .collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        let want = (5e-3f64 / (10.0 / 32768.0)).hypot((1.0f64 / 12.0).sqrt());
        assert!(
            (sd - want).abs() < 5.0 * want / (2.0 * n as f64).sqrt(),
            "{sd} against {want}"
        );
    }

    /// Drift adds r·t; the faults: saturated reads the rail, disconnected
    /// reads 0 V whatever the strain.
    #[test]
    fn drift_and_faults() {
        let mut c = cfg();
        c.drift = 1e-3;
        let mut g = StrainGauge::new(&c, 0);
        let q = 10.0 / 32768.0;
        assert_eq!(
            f64::from(g.read(0.0, 10.0, &Effects::NONE).raw),
            (1e-2f64 / q).round()
        );
        let mut g = StrainGauge::new(&cfg(), 0);
        let sat = Effects {
            gauge_rail: 1.0,
            ..Effects::NONE
        };
        assert_eq!(g.read(0.0, 0.0, &sat).raw, 32767);
        let off = Effects {
            gauge_disconnected: true,
            ..Effects::NONE
        };
        assert_eq!(g.read(1e-3, 0.0, &off).raw, 0);
    }
}
