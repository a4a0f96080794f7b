//! `flexcrank urdf`: the URDF the node publishes on /robot_description.

use std::path::PathBuf;

use flexcrank::ros::params::Params;
use flexcrank::ros::urdf::{urdf, ControlTopics};

use super::load_params;

/// Prints the mechanism's URDF (what /robot_description carries): links
/// base_link, crank_link, rod_link, slider_link, the joints crank_joint,
/// rod_joint (continuous) and slider_joint (prismatic) with the values
/// joint_states publishes, visuals and inertials from the config's
/// sections, and a <ros2_control> block for topic_based_ros2_control's
/// TopicBasedSystem (an effort command on crank_joint; docs/ros2_control.md).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mechanism config (ROS 2 parameter file); default: the node's embedded default.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The joint_commands topic the <ros2_control> block names.
    #[arg(long, value_name = "TOPIC", default_value = "/joint_commands")]
    commands_topic: String,
    /// The joint_states topic the <ros2_control> block names.
    #[arg(long, value_name = "TOPIC", default_value = "/joint_states")]
    states_topic: String,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let params = match &a.config {
        Some(path) => load_params(path)?,
        None => Params::embedded_default(),
    };
    let topics = ControlTopics {
        commands: a.commands_topic,
        states: a.states_topic,
    };
    print!("{}", urdf(&params, &topics));
    Ok(())
}
