//! The mechanism as a URDF, generated from the config: what
//! /robot_description carries and `flexcrank urdf` prints.
//!
//! URDF is a tree, so the loop is cut at the slider pin B (see
//! [`crate::scene`] for the frames):
//!
//! ```text
//! base_link ─ crank_joint (continuous, z, at O) ─ crank_link
//!           │                     └─ rod_joint (continuous, z, at (r, 0, 0)) ─ rod_link
//!           └ slider_joint (prismatic, x, at (0, e, 0)) ─ slider_link
//! ```
//!
//! with the joint values of joint_states (φ, ψ − φ, x_B), so that
//! robot_state_publisher fed with joint_states gives the node's own /tf.
//! Links are drawn as the tubes of their sections (a cylinder, the bore
//! not shown) and the slider as a cube of its mass; the inertials are
//! those of the tubes and of that cube. One `<ros2_control>` block makes
//! the same file serve a controller_manager through
//! topic_based_ros2_control's TopicBasedSystem: an effort command
//! interface on crank_joint, position, velocity and effort states on all
//! three joints (docs/ros2_control.md).

use std::fmt::Write;

use super::convert::JOINT_NAMES;
use super::params::Params;
use crate::scene::Geometry;

/// Where the ros2_control block points TopicBasedSystem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControlTopics {
    /// The resolved `joint_commands` topic.
    pub commands: String,
    /// The resolved `joint_states` topic.
    pub states: String,
}

impl Default for ControlTopics {
    /// The names of a node in the root namespace.
    fn default() -> Self {
        ControlTopics {
            commands: "/joint_commands".into(),
            states: "/joint_states".into(),
        }
    }
}

/// Inertia of a tube of mass m, outer and inner diameters D, d, length L,
/// along x: (ixx, iyy = izz) about its centre.
fn tube_inertia(m: f64, outer: f64, inner: f64, len: f64) -> (f64, f64) {
    let d2 = outer * outer + inner * inner;
    (m * d2 / 8.0, m * (d2 / 16.0 + len * len / 12.0))
}

/// A number for a visual or an inertial: 6 significant digits are far
/// finer than anything drawn or any inertia the solver uses (it does not).
struct Sig(f64);

impl std::fmt::Display for Sig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() {
            return write!(f, "{v}");
        }
        let digits = (5 - v.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        write!(f, "{s}")
    }
}

/// The URDF of the configured mechanism.
pub fn urdf(params: &Params, topics: &ControlTopics) -> String {
    let m = &params.model;
    let g = Geometry::new(m);
    let (r, l, e) = (g.crank_length, g.rod_length, g.offset);
    let inner = |a: f64, dm: f64| {
        // d² = D² − 4A/π of the tube the section describes (0: a bar).
        (dm * dm - 4.0 * a / std::f64::consts::PI).max(0.0).sqrt()
    };
    let mut u = String::new();
    let w = &mut u;
    let _ = writeln!(w, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        w,
        "<!-- flexcrank's slider-crank, generated from its config: crank {r} m, rod {l} m, \
         slider offset {e} m, formulation {}. Joint values as on joint_states: \
         crank_joint = phi, rod_joint = psi - phi, slider_joint = x_B. -->",
        m.formulation.as_str()
    );
    let _ = writeln!(w, "<robot name=\"flexcrank\">");
    for (name, rgba) in [
        ("crank", "0.85 0.45 0.1 1"),
        ("rod", "0.2 0.45 0.8 1"),
        ("slider", "0.35 0.35 0.35 1"),
        ("guide", "0.7 0.7 0.7 1"),
    ] {
        let _ = writeln!(
            w,
            "  <material name=\"{name}\"><color rgba=\"{rgba}\"/></material>"
        );
    }
    // The base carries the slider's guide, drawn along the stroke.
    let (x_min, x_max) = (
        ((l - r).powi(2) - e * e).max(0.0).sqrt(),
        ((l + r).powi(2) - e * e).sqrt(),
    );
    let s = g.slider_edge;
    let _ = writeln!(w, "  <link name=\"base_link\">");
    let _ = writeln!(
        w,
        "    <visual><origin xyz=\"{} {e} {}\"/><geometry><box size=\"{} {} {}\"/></geometry><material name=\"guide\"/></visual>",
        Sig(0.5 * (x_min + x_max)),
        Sig(g.rod_z - 0.5 * s - 0.0025),
        Sig(x_max - x_min + s),
        Sig(s),
        0.005
    );
    let _ = writeln!(w, "  </link>");
    for (name, len, area, line_mass, dm, z, material) in [
        (
            "crank_link",
            r,
            m.crank.area,
            m.crank.area * m.crank.density,
            g.crank_diameter,
            0.0,
            "crank",
        ),
        (
            "rod_link",
            l,
            m.rod.area,
            m.rod.area * m.rod.density,
            g.rod_diameter,
            g.rod_z,
            "rod",
        ),
    ] {
        let mass = line_mass * len;
        let (ixx, iyy) = tube_inertia(mass, dm, inner(area, dm), len);
        let _ = writeln!(w, "  <link name=\"{name}\">");
        let _ = writeln!(
            w,
            "    <visual><origin xyz=\"{} 0 {}\" rpy=\"0 {} 0\"/><geometry><cylinder radius=\"{}\" length=\"{len}\"/></geometry><material name=\"{material}\"/></visual>",
            0.5 * len,
            Sig(z),
            std::f64::consts::FRAC_PI_2,
            Sig(0.5 * dm)
        );
        let _ = writeln!(
            w,
            "    <inertial><origin xyz=\"{} 0 {}\"/><mass value=\"{}\"/><inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/></inertial>",
            0.5 * len,
            Sig(z),
            Sig(mass),
            Sig(ixx),
            Sig(iyy),
            Sig(iyy)
        );
        let _ = writeln!(w, "  </link>");
    }
    let ms = m.slider.mass;
    let is = ms * s * s / 6.0;
    let _ = writeln!(w, "  <link name=\"slider_link\">");
    let _ = writeln!(
        w,
        "    <visual><origin xyz=\"0 0 {}\"/><geometry><box size=\"{s} {s} {s}\"/></geometry><material name=\"slider\"/></visual>",
        Sig(g.rod_z),
        s = Sig(s)
    );
    let _ = writeln!(
        w,
        "    <inertial><origin xyz=\"0 0 {}\"/><mass value=\"{ms}\"/><inertia ixx=\"{is}\" ixy=\"0\" ixz=\"0\" iyy=\"{is}\" iyz=\"0\" izz=\"{is}\"/></inertial>",
        Sig(g.rod_z),
        is = Sig(is)
    );
    let _ = writeln!(w, "  </link>");
    let nc = &params.node;
    let [crank_j, rod_j, slider_j] = JOINT_NAMES;
    let _ = writeln!(
        w,
        "  <joint name=\"{crank_j}\" type=\"continuous\"><parent link=\"base_link\"/><child link=\"crank_link\"/>\
         <origin xyz=\"0 0 0\"/><axis xyz=\"0 0 1\"/><limit effort=\"{}\" velocity=\"{}\"/></joint>",
        nc.max_torque, nc.max_speed
    );
    let _ = writeln!(
        w,
        "  <joint name=\"{rod_j}\" type=\"continuous\"><parent link=\"crank_link\"/><child link=\"rod_link\"/>\
         <origin xyz=\"{r} 0 0\"/><axis xyz=\"0 0 1\"/></joint>"
    );
    // ẋ_B = r φ̇ (cos φ tan ψ − sin φ), |tan ψ| ≤ (r + |e|)/√(l² − (r + |e|)²).
    let _ = writeln!(
        w,
        "  <joint name=\"{slider_j}\" type=\"prismatic\"><parent link=\"base_link\"/><child link=\"slider_link\"/>\
         <origin xyz=\"0 {e} 0\"/><axis xyz=\"1 0 0\"/><limit lower=\"{}\" upper=\"{}\" effort=\"0\" velocity=\"{}\"/></joint>",
        Sig(x_min),
        Sig(x_max),
        Sig(nc.max_speed * r * (1.0 + (r + e.abs()) / (l * l - (r + e.abs()).powi(2)).sqrt()))
    );
    let _ = writeln!(w, "  <ros2_control name=\"flexcrank\" type=\"system\">");
    let _ = writeln!(w, "    <hardware>");
    let _ = writeln!(
        w,
        "      <plugin>topic_based_ros2_control/TopicBasedSystem</plugin>"
    );
    let _ = writeln!(
        w,
        "      <param name=\"joint_commands_topic\">{}</param>",
        topics.commands
    );
    let _ = writeln!(
        w,
        "      <param name=\"joint_states_topic\">{}</param>",
        topics.states
    );
    let _ = writeln!(
        w,
        "      <!-- TopicBasedSystem sends only when positions move past this; -1: every cycle (effort) -->"
    );
    let _ = writeln!(
        w,
        "      <param name=\"trigger_joint_command_threshold\">-1</param>"
    );
    let _ = writeln!(w, "    </hardware>");
    for (i, j) in JOINT_NAMES.iter().enumerate() {
        let _ = writeln!(w, "    <joint name=\"{j}\">");
        if i == 0 {
            let _ = writeln!(
                w,
                "      <command_interface name=\"effort\"><param name=\"min\">{}</param><param name=\"max\">{}</param></command_interface>",
                -nc.max_torque,
                nc.max_torque
            );
        }
        for si in ["position", "velocity", "effort"] {
            let _ = writeln!(w, "      <state_interface name=\"{si}\"/>");
        }
        let _ = writeln!(w, "    </joint>");
    }
    let _ = writeln!(w, "  </ros2_control>");
    let _ = writeln!(w, "</robot>");
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Well-formed enough for a line-level look: every tag the tree needs,
    /// once; the full parse is tests/ros_viz.rs's (with urdf-parser-py).
    #[test]
    fn urdf_names_the_tree_and_the_control_block() {
        let u = urdf(&Params::embedded_default(), &ControlTopics::default());
        for tag in [
            "<link name=\"base_link\">",
            "<link name=\"crank_link\">",
            "<link name=\"rod_link\">",
            "<link name=\"slider_link\">",
            "<joint name=\"crank_joint\" type=\"continuous\">",
            "<joint name=\"rod_joint\" type=\"continuous\">",
            "<joint name=\"slider_joint\" type=\"prismatic\">",
            "<origin xyz=\"0.1 0 0\"/>",
            "<param name=\"joint_commands_topic\">/joint_commands</param>",
            "<param name=\"trigger_joint_command_threshold\">-1</param>",
        ] {
            assert_eq!(u.matches(tag).count(), 1, "{tag} in\n{u}");
        }
        assert_eq!(u.matches("<command_interface").count(), 1);
        assert!(!u.contains("NaN") && !u.contains("inf"), "{u}");
    }

    #[test]
    fn six_significant_digits() {
        for (v, s) in [
            (0.30000000000000004, "0.3"),
            (0.022290604796673046, "0.0222906"),
            (125.81988897471612, "125.82"),
            (9.620499999999998e-5, "0.000096205"),
            (0.0, "0"),
            (1234567.0, "1234567"),
        ] {
            assert_eq!(Sig(v).to_string(), s);
        }
    }

    /// A tube's inertia against the solid cylinder's (d = 0):
    /// ixx = m R²/2, iyy = m (3R² + L²)/12.
    #[test]
    fn tube_inertia_reduces_to_the_cylinder() {
        let (m, d, l) = (2.0, 0.04, 0.3);
        let (ixx, iyy) = tube_inertia(m, d, 0.0, l);
        let r = d / 2.0;
        assert!((ixx - m * r * r / 2.0).abs() < 1e-15);
        assert!((iyy - m * (3.0 * r * r + l * l) / 12.0).abs() < 1e-15);
    }
}
