"""Closed loop through DDS, the HIL use itself, made deterministic: the
node runs in lockstep (one control period per command), and a PI speed
controller in rclpy answers each joint_states message with the next
torque_command. Prints the speed and midspan-deflection record of the last
seconds of simulated time as JSON.

Start-up: samples sent before discovery are lost, so the controller sends
zero torque every 50 ms until the first state comes back. Each of those
commands that got through advances the node one period at rest (zero
torque, zero initial speed: the state stays exactly at rest), so however
many there were, the loop then starts from the same state. The controller
lets them drain until two /diagnostics reports have passed (a second of
the node's wall time, far longer than a round trip), then answers the last
state, and from then on exactly one command per state: the same run on
every machine.

With TOPIC joint_commands the controller speaks as
topic_based_ros2_control's TopicBasedSystem does: sensor_msgs/JointState
on /joint_commands (reliable, keep-last 1: rclcpp::QoS(1)), every joint
named, `effort` only for crank_joint; and it reads joint_states as
TopicBasedSystem subscribes them (SensorDataQoS: best effort, keep-last
5). Before closing the loop it sends three malformed commands, one per
/diagnostics report (a keep-last-1 writer would overwrite unsent ones),
each of which the node must refuse and count without advancing.

usage: pi_speed.py SETPOINT_RAD_S SIM_DURATION_S [torque_command|joint_commands]
"""
import sys

import rclpy
from rclpy.node import Node

from diagnostic_msgs.msg import DiagnosticArray
from flexcrank_msgs.msg import MechanismState
from sensor_msgs.msg import JointState
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from std_msgs.msg import Float64

from common import emit, spin_until

SETPOINT = float(sys.argv[1])
DURATION = float(sys.argv[2])
TOPIC = sys.argv[3] if len(sys.argv) > 3 else "torque_command"
JOINTS = ["crank_joint", "rod_joint", "slider_joint"]
# Refused by the node: no crank_joint; two efforts for three names; a NaN.
BAD = [(["rod_joint", "slider_joint"], [0.1]), (JOINTS, [0.1, 0.2]), (JOINTS, [float("nan")])]
# Gains for J(φ) ≈ 1.7e-3..3.7e-3 kg m²: a ~130 rad/s loop (Kp/J) with the
# integral zero at ~29 rad/s. The inertia ripple ½J′φ̇² (at twice the
# revolution frequency, 10 rad/s at 5 rad/s) is held to ~1 % by
# |1 + L| ≈ 40 there; in lockstep the loop has one control period (1 ms)
# of delay, which costs ~7° of the ~77° phase margin.
KP, KI = 0.35, 10.0

rclpy.init()
node = Node("pi_speed_controller")
if TOPIC == "joint_commands":
    pub = node.create_publisher(JointState, "/joint_commands", QoSProfile(depth=1))
else:
    pub = node.create_publisher(Float64, "/torque_command", 10)
st = {"phase": "start", "diags": 0, "last": None, "integral": 0.0, "t_prev": None,
      "t0": None, "speeds": [], "defl": [], "n": 0, "bad_sent": 0, "refused": [], "diag": None}


def send(torque, names=None, effort=None):
    if TOPIC == "joint_commands":
        m = JointState(name=names or JOINTS, effort=[torque] if effort is None else effort)
        m.header.stamp = node.get_clock().now().to_msg()
        pub.publish(m)
    else:
        pub.publish(Float64(data=torque))


def stamp(m):
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def answer(m):
    t, w = stamp(m), m.velocity[0]
    e = SETPOINT - w
    if st["t_prev"] is not None:
        st["integral"] += e * (t - st["t_prev"])
    st["t_prev"] = t
    send(KP * e + KI * st["integral"])
    st["speeds"].append((t - st["t0"], w))
    st["n"] += 1


def on_joints(m):
    st["last"] = m
    if st["phase"] == "start":
        st["phase"] = "drain"
    elif st["phase"] == "run":
        answer(m)


def diag_value(m, key):
    for s in m.status:
        for kv in s.values:
            if kv.key == key:
                return kv.value
    return None


def start_loop():
    st["phase"] = "run"
    st["t0"] = stamp(st["last"])
    answer(st["last"])


def on_diag(m):
    st["diag"] = {kv.key: kv.value for s in m.status for kv in s.values}
    if st["phase"] == "drain":
        st["diags"] += 1
        if st["diags"] >= 2:
            if TOPIC == "joint_commands":
                st["phase"] = "bad"
            else:
                start_loop()
    if st["phase"] == "bad":
        refused = int(diag_value(m, "joint_commands_refused") or 0)
        st["refused"].append(refused)
        if refused == st["bad_sent"] and st["bad_sent"] < len(BAD):
            names, effort = BAD[st["bad_sent"]]
            send(0.0, names, effort)
            st["bad_sent"] += 1
        elif refused == len(BAD):
            start_loop()


def on_state(m):
    if st["phase"] == "run":
        st["defl"].append((stamp(m) - st["t0"], m.mid_defl, m.crank_angle, m.crank_speed,
                           m.crank_acceleration, m.rod_angle, m.rod_angular_velocity))


def kick():
    if st["phase"] == "start":
        send(0.0)


if TOPIC == "joint_commands":
    node.create_subscription(JointState, "/joint_states", on_joints, qos_profile_sensor_data)
else:
    node.create_subscription(JointState, "/joint_states", on_joints, 10)
node.create_subscription(MechanismState, "/mechanism_state", on_state, 10)
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
node.create_timer(0.05, kick)
if not spin_until(node, lambda: st["phase"] == "run", 30.0):
    emit({"error": f"no loop: phase {st['phase']}"})
    sys.exit(1)
done = spin_until(node, lambda: st["speeds"] and st["speeds"][-1][0] >= DURATION, 120.0)
if TOPIC == "joint_commands":
    # The count the node reports covers every answer once a /diagnostics
    # report after the last one has come (the reports lag by up to a
    # period of the node's wall time): wait for that report.
    def counted():
        d = st["diag"] or {}
        return int(d.get("joint_commands_received", 0)) >= st["n"] + len(BAD)
    spin_until(node, counted, 10.0)
t_end = st["speeds"][-1][0]
last = [w for (t, w) in st["speeds"] if t > t_end - 2.0]
defl = [d[1] for d in st["defl"] if d[0] > t_end - 2.0]
emit({
    "completed": bool(done),
    "messages": st["n"],
    "sim_time": t_end,
    "last_speeds_min": min(last), "last_speeds_max": max(last),
    "last_speeds_mean": sum(last) / len(last), "last_count": len(last),
    "defl_max_abs": max(abs(d) for d in defl), "defl_count": len(defl),
    "defl_finite": all(d == d and abs(d) < 1.0 for d in defl),
    # (t, mid_defl, phi, phi_dot, phi_ddot, psi, psi_dot) of the last 2.5 s.
    "states": [list(d) for d in st["defl"] if d[0] > t_end - 2.5],
    "refused_seen": st["refused"],
    "last_diag": st["diag"],
})
node.destroy_node()
rclpy.shutdown()
