//! Finite elements: the beam element, band matrices, the mechanism mesh,
//! and the linear-system seam the integrators consume.

pub mod band;
pub mod beam;
pub mod link;
pub mod mesh;
pub mod system;
