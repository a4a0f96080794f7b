//! The rig's random numbers: one stream per channel, from (seed, channel).
//!
//! ChaCha8 is a counter-based generator: its key is the seed, and its
//! 64-bit stream number selects one of 2⁶⁴ independent sequences under
//! that key. Each noisy channel draws from its own stream, one draw per
//! tick whatever its settings, so a channel's sequence for a seed does not
//! depend on which other channels are switched on, and a noise of zero
//! still takes its draw (turning one channel's noise on changes no other
//! channel's values). ChaCha8's output is fixed across versions and
//! platforms; the normal deviates are rand_distr's ziggurat over it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// A channel's stream number (stable: a bag's noise depends on them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The encoder's count noise.
    Encoder = 1,
    /// The strain gauge's voltage noise.
    StrainGauge = 2,
}

/// One channel's generator.
#[derive(Debug, Clone)]
pub struct Noise {
    rng: ChaCha8Rng,
    seed: u64,
    stream: Stream,
}

impl Noise {
    /// The stream `stream` under `seed`, at its start.
    pub fn new(seed: u64, stream: Stream) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream as u64);
        Noise { rng, seed, stream }
    }

    /// Back to the stream's start.
    pub fn restart(&mut self) {
        *self = Noise::new(self.seed, self.stream);
    }

    /// The next standard normal deviate.
    pub fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streams of one seed are distinct, each restarts where it began,
    /// and another seed gives another sequence.
    #[test]
    fn streams_are_independent_and_repeatable() {
        let draw = |seed, s| {
            let mut n = Noise::new(seed, s);
            (0..8).map(|_| n.normal()).collect::<Vec<_>>()
        };
        let a = draw(7, Stream::Encoder);
        assert_eq!(a, draw(7, Stream::Encoder));
        assert_ne!(a, draw(7, Stream::StrainGauge));
        assert_ne!(a, draw(8, Stream::Encoder));
        let mut n = Noise::new(7, Stream::Encoder);
        let _ = n.normal();
        n.restart();
        assert_eq!(n.normal(), a[0]);
    }

    /// 10⁵ deviates have mean 0 and variance 1 within five standard errors
    /// of each (σ/√n = 0.0032 for the mean, √(2/n) = 0.0045 for the
    /// variance): a failure is a wrong distribution, not bad luck (5σ:
    /// one run in 1.7 million).
    #[test]
    fn deviates_are_standard_normal() {
        let n = 100_000;
        let mut g = Noise::new(1, Stream::StrainGauge);
        let x: Vec<f64> = (0..n).map(|_| g.normal()).collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        assert!(mean.abs() < 5.0 / (n as f64).sqrt(), "mean {mean}");
        assert!(
            (var - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
            "var {var}"
        );
    }
}
