"""A real ROS 2 (rclpy, Fast DDS) peer of the flexcrank node.

Subscribes joint_states, /clock, /diagnostics and mechanism_state (with the
flexcrank_msgs type built from msg/), publishes torque commands, calls
~/pause and ~/reset, and reads parameters. Prints what it saw as JSON.
"""
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray
from flexcrank_msgs.msg import MechanismState
from rcl_interfaces.srv import GetParameters, ListParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from common import call, emit, spin_until

COMMAND = float(sys.argv[1]) if len(sys.argv) > 1 else 0.25

rclpy.init()
node = Node("observer")
seen = {"js": [], "clock": [], "diag": [], "ms": []}
node.create_subscription(JointState, "/joint_states", lambda m: seen["js"].append(m), 100)
node.create_subscription(MechanismState, "/mechanism_state", lambda m: seen["ms"].append(m), 100)
node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen["diag"].append(m), 10)
# /clock as use_sim_time nodes read it: best effort, depth 1.
node.create_subscription(Clock, "/clock", lambda m: seen["clock"].append(m),
                         QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
pub = node.create_publisher(Float64, "/torque_command", 10)
out = {}

ok = spin_until(node, lambda: seen["js"] and seen["ms"] and seen["clock"], 10.0)
out["discovered"] = bool(ok)

# Commands: publish for a while, then look at what the node applied.
t_end = time.monotonic() + 1.5
while time.monotonic() < t_end:
    pub.publish(Float64(data=COMMAND))
    rclpy.spin_once(node, timeout_sec=0.002)
spin_until(node, lambda: len(seen["diag"]) >= 1, 3.0)
ms = seen["ms"][-1]
js = seen["js"][-1]
out["js_names"] = list(js.name)
out["js_position"] = list(js.position)
out["js_velocity"] = list(js.velocity)
out["js_effort"] = list(js.effort)
out["js_stamp"] = js.header.stamp.sec + js.header.stamp.nanosec * 1e-9
out["ms_stamp"] = ms.header.stamp.sec + ms.header.stamp.nanosec * 1e-9
# The latest MechanismState and the JointState with the same stamp.
by_stamp = {(j.header.stamp.sec, j.header.stamp.nanosec): j for j in seen["js"]}
same = [m for m in seen["ms"] if (m.header.stamp.sec, m.header.stamp.nanosec) in by_stamp]
if same:
    js = by_stamp[(same[-1].header.stamp.sec, same[-1].header.stamp.nanosec)]
    out["js_position"] = list(js.position)
    out["js_velocity"] = list(js.velocity)
    out["js_effort"] = list(js.effort)
out["ms_same_stamp"] = None if not same else {
    "crank_angle": same[-1].crank_angle, "crank_speed": same[-1].crank_speed,
    "rod_angle": same[-1].rod_angle, "rod_angular_velocity": same[-1].rod_angular_velocity,
    "slider_position": same[-1].slider_position, "slider_velocity": same[-1].slider_velocity,
    "torque": same[-1].torque,
}
out["ms"] = {
    "step": ms.step, "torque": ms.torque, "torque_command": ms.torque_command,
    "torque_source": ms.torque_source, "dof_names": list(ms.dof_names),
    "dof_values": list(ms.dof_values), "dof_rates": list(ms.dof_rates),
    "nodes": [[n.link, n.number, n.s, n.u, n.w, n.theta, n.axial, n.transverse] for n in ms.nodes],
    "mid_defl": ms.mid_defl, "solver_status": ms.solver_status, "status_message": ms.status_message,
    "crank_angle": ms.crank_angle, "crank_acceleration": ms.crank_acceleration,
}
clocks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in seen["clock"]]
out["clock_first_last"] = [clocks[0], clocks[-1]] if clocks else None
stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in seen["js"]]
out["js_monotonic"] = all(b > a for a, b in zip(stamps, stamps[1:]))
out["js_count"] = len(seen["js"])
d = seen["diag"][-1].status[0]
out["diag"] = {"level": int.from_bytes(d.level, "little") if isinstance(d.level, bytes) else int(d.level),
               "name": d.name, "message": d.message, "values": {kv.key: kv.value for kv in d.values}}

# A use_sim_time node's clock follows /clock.
from rclpy.parameter import Parameter
simnode = Node("sim_time_user", parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)])
spin_until(simnode, lambda: simnode.get_clock().now().nanoseconds > 0, 5.0)
spin_until(node, lambda: False, 0.1)
t_sim = simnode.get_clock().now().nanoseconds * 1e-9
last_clock = seen["clock"][-1].clock
out["sim_time_clock"] = [t_sim, last_clock.sec + last_clock.nanosec * 1e-9]

# Parameters, as `ros2 param get/list` read them.
gp = node.create_client(GetParameters, "/flexcrank/get_parameters")
r = call(node, gp, GetParameters.Request(names=["dt", "mesh.n_rod", "torque.source", "node.publish_rate"]))
out["params"] = None if r is None else [
    [v.type, v.double_value, v.integer_value, v.string_value] for v in r.values]
lp = node.create_client(ListParameters, "/flexcrank/list_parameters")
r = call(node, lp, ListParameters.Request())
out["param_names"] = None if r is None else list(r.result.names)

# Pause: the clock stops; resume: it moves on.
pause = node.create_client(SetBool, "/flexcrank/pause")
r = call(node, pause, SetBool.Request(data=True))
out["pause"] = None if r is None else [r.success, r.message]
spin_until(node, lambda: False, 0.3)
n_before = len(seen["clock"]); c_before = seen["clock"][-1].clock
spin_until(node, lambda: False, 0.5)
c_after = seen["clock"][-1].clock
out["paused_clock_advanced"] = (c_after.sec, c_after.nanosec) != (c_before.sec, c_before.nanosec)
r = call(node, pause, SetBool.Request(data=False))
out["resume"] = None if r is None else [r.success, r.message]
spin_until(node, lambda: False, 0.3)
c_resumed = seen["clock"][-1].clock
out["resumed_clock_advanced"] = (c_resumed.sec, c_resumed.nanosec) != (c_after.sec, c_after.nanosec)

# Reset: back to step 0 and t = 0.
reset = node.create_client(Trigger, "/flexcrank/reset")
step_before = seen["ms"][-1].step
r = call(node, reset, Trigger.Request())
out["reset"] = None if r is None else [r.success, r.message]
# States published before the reset may still be in flight: wait for the
# first one that went back.
seen["ms"].clear()
after = lambda: [m for m in seen["ms"] if m.step < step_before]
spin_until(node, lambda: len(after()) > 0, 3.0)
first = after()[0] if after() else None
out["step_before_reset"] = step_before
out["step_after_reset"] = first.step if first else None
out["time_after_reset"] = (first.header.stamp.sec + first.header.stamp.nanosec * 1e-9) if first else None
emit(out)
node.destroy_node()
rclpy.shutdown()
