//! flexcrank: the flexible planar slider-crank of Hać (Euler-Bernoulli beam
//! elements, rigid-body motion plus elastic vibration, Rayleigh damping,
//! machining tolerances of a tube-shaped connecting rod), simulated in real
//! time.
//!
//! Layers, each importing only the ones before it:
//!
//! 1. The numerical core — plain functions and types over nalgebra; no
//!    file, terminal or network I/O, no async, no DDS:
//!    [`stats`], [`section`] → [`fem`] → [`mechanism`] → [`solver`] →
//!    [`model`] (the formulations and their checked config) → [`sim`] (the
//!    facade) → [`rig`] (the test rig's instruments: encoder, motor,
//!    strain gauge, faults) → [`study`] (offline studies).
//! 2. Storage and wiring — these do I/O: [`files`] (atomic writes) →
//!    [`bag`] (rosbag2 storage, no ROS types) →
//!    [`foxglove`](mod@crate::foxglove) (the live view, over the Foxglove
//!    WebSocket protocol; no ROS types) → [`ros`] (messages, the node, the
//!    parameter-file format, the recorder) → [`replay`] (sim + bag +
//!    messages).
//! 3. The command line (`src/cli`, in the binary).

#![warn(missing_docs)]

pub mod bag;
pub mod fem;
pub mod files;
pub mod foxglove;
pub mod mechanism;
pub mod model;
pub mod replay;
pub mod rig;
pub mod ros;
pub mod scene;
pub mod section;
pub mod sim;
pub mod solver;
pub mod stats;
pub mod study;

pub use model::{ModelConfig, StartError, State, StepError, TorqueSource};
pub use sim::Simulator;

/// An error and every error under it, joined by ": " (each cause once):
/// what logs and diagnostics print, as `anyhow`'s `{:#}` does.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut under = e.source();
    while let Some(u) = under {
        let s = u.to_string();
        if !text.ends_with(&s) {
            text.push_str(": ");
            text.push_str(&s);
        }
        under = u.source();
    }
    text
}
