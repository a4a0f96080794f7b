//! Finite elements: the beam element, band matrices, the mechanism mesh.

pub mod band;
pub mod beam;
pub mod mesh;
