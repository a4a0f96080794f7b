"""What RViz would see of the node, read by rclpy: /robot_description as a
late joiner, /tf (tf2_msgs built from source by tests/setup-ros), the
markers, with joint_states and mechanism_state to compare them against.

The peer first follows /clock until the node's simulated time passes
LATE_S; only then does it create its /robot_description subscription
(reliable, transient local, depth 1, as RViz's RobotModel display does),
so it can only get the URDF from the node's durable history. It parses
the URDF with urdf-parser-py and with yourdfpy and computes yourdfpy's
forward kinematics at the joint values of received mechanism_states.
Prints what it found as JSON; the Rust test judges.

usage: viz.py LATE_S
"""
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from flexcrank_msgs.msg import MechanismState
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from common import emit, spin_until

LATE = float(sys.argv[1])

rclpy.init()
node = Node("viz_observer")
seen = {"clock": 0.0, "urdf": [], "tf": {}, "ms": {}, "js": {}, "markers": []}


def key(stamp):
    return (stamp.sec, stamp.nanosec)


def on_clock(m):
    seen["clock"] = m.clock.sec + m.clock.nanosec * 1e-9


node.create_subscription(Clock, "/clock", on_clock,
                         QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
out = {}
out["clock_reached"] = spin_until(node, lambda: seen["clock"] > LATE, 30.0)
out["clock_at_subscribe"] = seen["clock"]

# The late joiner, with robot_state_publisher's QoS.
latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(String, "/robot_description", lambda m: seen["urdf"].append(m.data), latched)
node.create_subscription(
    TFMessage, "/tf",
    lambda m: seen["tf"].setdefault(key(m.transforms[0].header.stamp), m), 100)
node.create_subscription(
    MechanismState, "/mechanism_state",
    lambda m: seen["ms"].setdefault(key(m.header.stamp), m), 100)
node.create_subscription(
    JointState, "/joint_states", lambda m: seen["js"].setdefault(key(m.header.stamp), m), 100)
node.create_subscription(MarkerArray, "/visualization_marker_array",
                         lambda m: seen["markers"].append(m), 10)


def matched_markers():
    return [m for m in seen["markers"] if key(m.markers[0].header.stamp) in seen["ms"]
            and key(m.markers[0].header.stamp) in seen["tf"]]


out["got_urdf"] = spin_until(node, lambda: len(seen["urdf"]) > 0, 10.0)
out["got_all"] = spin_until(
    node, lambda: len(matched_markers()) >= 3 and len(seen["tf"]) >= 200, 20.0)
urdf = seen["urdf"][0] if seen["urdf"] else ""
out["urdf_count"] = len(seen["urdf"])

# urdf-parser-py: the tree as the issue describes it.
from urdf_parser_py.urdf import URDF as Parsed  # noqa: E402

robot = Parsed.from_xml_string(urdf)
out["links"] = sorted(link.name for link in robot.links)
out["joints"] = {j.name: {"type": j.type, "parent": j.parent, "child": j.child,
                          "axis": list(j.axis) if j.axis is not None else None,
                          "xyz": list(j.origin.xyz) if j.origin is not None else None}
                 for j in robot.joints}
out["root"] = robot.get_root()

# yourdfpy: forward kinematics at the published joint values.
import io  # noqa: E402

import yourdfpy  # noqa: E402

y = yourdfpy.URDF.load(io.StringIO(urdf), load_meshes=False, build_scene_graph=True,
                       build_collision_scene_graph=False, load_collision_meshes=False)
fk = []
for k, m in list(seen["ms"].items())[-50:]:
    y.update_cfg({"crank_joint": m.crank_angle, "rod_joint": m.rod_angle - m.crank_angle,
                  "slider_joint": m.slider_position})
    t_rod = y.get_transform("rod_link", "base_link")
    t_sl = y.get_transform("slider_link", "base_link")
    far = t_rod @ np.array([0.0, 0.0, 0.0, 1.0])
    fk.append({"stamp": list(k), "rod_origin": far[:3].tolist(),
               "rod_x_axis": t_rod[:3, 0].tolist(), "slider_origin": t_sl[:3, 3].tolist(),
               "slider": m.slider_position,
               "nodes": [[n.link, n.number, n.s, n.axial, n.transverse] for n in m.nodes]})
out["fk"] = fk


def tf_plain(m):
    return [{"parent": t.header.frame_id, "child": t.child_frame_id,
             "t": [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
             "q": [t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
                   t.transform.rotation.w]} for t in m.transforms]


pairs = []
for k, tf in list(seen["tf"].items())[-100:]:
    js = seen["js"].get(k)
    if js is not None:
        pairs.append({"stamp": list(k), "tf": tf_plain(tf), "position": list(js.position)})
out["tf_js"] = pairs

mk = []
for ma in matched_markers()[-5:]:
    k = key(ma.markers[0].header.stamp)
    ms = seen["ms"][k]
    mk.append({
        "stamp": list(k),
        "mid_defl": ms.mid_defl,
        "slider": ms.slider_position,
        "nodes": [[n.link, n.number, n.s, n.axial, n.transverse] for n in ms.nodes],
        "tf": tf_plain(seen["tf"][k]),
        "markers": [{"ns": m.ns, "frame": m.header.frame_id, "type": m.type,
                     "frame_locked": m.frame_locked, "text": m.text,
                     "points": [[p.x, p.y, p.z] for p in m.points],
                     "colors": len(m.colors)} for m in ma.markers],
    })
out["markers"] = mk
emit(out)
node.destroy_node()
rclpy.shutdown()
