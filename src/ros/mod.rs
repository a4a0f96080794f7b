//! The ROS 2 layer: thin wiring around [`crate::sim::Simulator`], no physics.
//!
//! - [`msgs`]: wire types and their CDR encoding; [`schemas`]: their
//!   definitions and type hashes for bags;
//! - [`topics`]: the table of the node's topics; [`convert`]: state to
//!   messages; [`diagnostics`]: the /diagnostics report;
//! - [`args`]: `--ros-args`; [`params`]: the parameter-file format and the
//!   node's settings;
//! - [`pacer`]: absolute-deadline timing; [`ticker`]: the tick loop;
//!   [`inputs`]: commands in; [`outputs`]: states out; [`services`];
//!   [`recorder`]; [`node`]: the node itself, wiring them; [`peer`]: a
//!   ros2-client node and topics for programs that talk to it.

pub mod args;
pub mod convert;
pub mod diagnostics;
pub mod inputs;
pub mod msgs;
pub mod node;
pub mod outputs;
pub mod pacer;
pub mod params;
pub mod peer;
pub mod qos;
pub mod recorder;
pub mod schemas;
pub mod security;
pub mod services;
pub mod ticker;
pub mod topics;
pub mod urdf;
pub mod visuals;
