//! flexcrank: the flexible planar slider-crank of Hać (Euler-Bernoulli beam
//! elements, rigid-body motion plus elastic vibration, Rayleigh damping,
//! machining tolerances of a tube-shaped connecting rod), simulated in real
//! time.
//!
//! Layers, data flowing one way:
//! [`section`] → [`fem`] → [`mechanism`] → [`solver`] → [`sim`] → [`study`]
//! → command line (`src/cli`). Everything here is plain numerics: no I/O, no async,
//! no DDS.

#![warn(missing_docs)]

pub mod bag;
pub mod config;
pub mod fem;
pub mod mechanism;
pub mod ros;
pub mod section;
pub mod sim;
pub mod solver;
pub mod study;

pub use config::{Config, ConfigError, TorqueSource};
pub use sim::{Model, Simulator, State, StepError};
