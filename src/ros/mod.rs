//! The ROS 2 layer: wire types, arguments and parameters, the tick loop,
//! the node. Thin wiring around [`crate::sim::Simulator`]; no physics.

pub mod args;
pub mod msgs;
pub mod node;
pub mod params;
pub mod recorder;
pub mod ticker;
