"""Closed loop through DDS, the HIL use itself: a PI speed controller in
rclpy holds the crank at a set speed by publishing torque_command from
each joint_states message. Prints the speed and midspan-deflection record
of the last seconds as JSON.

usage: pi_speed.py SETPOINT_RAD_S DURATION_S
"""
import sys
import time

import rclpy
from rclpy.node import Node

from flexcrank_msgs.msg import MechanismState
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from common import emit, spin_until

SETPOINT = float(sys.argv[1])
DURATION = float(sys.argv[2])
# Gains for J(φ) ≈ 1.7e-3..3.7e-3 kg m²: a ~130 rad/s loop (Kp/J) with the
# integral zero at ~29 rad/s. The inertia ripple ½J′φ̇² (at twice the
# revolution frequency, 10 rad/s at 5 rad/s) is held to ~1 % by
# |1 + L| ≈ 40 there; the phase margin (~77°) survives ~10 ms of delay in
# this process, so one competing CPU hog on two cores does not upset it.
KP, KI = 0.35, 10.0

rclpy.init()
node = Node("pi_speed_controller")
pub = node.create_publisher(Float64, "/torque_command", 10)
state = {"integral": 0.0, "t_prev": None, "speeds": [], "defl": [], "n": 0}


def on_joints(m):
    t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    w = m.velocity[0]
    e = SETPOINT - w
    if state["t_prev"] is not None:
        dt = t - state["t_prev"]
        if 0 < dt < 0.1:
            state["integral"] += e * dt
    state["t_prev"] = t
    tau = KP * e + KI * state["integral"]
    pub.publish(Float64(data=tau))
    state["speeds"].append((t, w))
    state["n"] += 1


def on_state(m):
    t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    state["defl"].append((t, m.mid_defl, m.crank_angle, m.crank_speed, m.crank_acceleration,
                          m.rod_angle, m.rod_angular_velocity))


node.create_subscription(JointState, "/joint_states", on_joints, 10)
node.create_subscription(MechanismState, "/mechanism_state", on_state, 10)
spin_until(node, lambda: state["n"] > 0, 10.0)
t0 = time.monotonic()
spin_until(node, lambda: time.monotonic() - t0 > DURATION, DURATION + 1)
t_end = state["speeds"][-1][0]
last = [w for (t, w) in state["speeds"] if t > t_end - 2.0]
defl = [d[1] for d in state["defl"] if d[0] > t_end - 2.0]
emit({
    "messages": state["n"],
    "sim_time": t_end,
    "last_speeds_min": min(last), "last_speeds_max": max(last),
    "last_speeds_mean": sum(last) / len(last), "last_count": len(last),
    "defl_max_abs": max(abs(d) for d in defl), "defl_count": len(defl),
    "defl_finite": all(d == d and abs(d) < 1.0 for d in defl),
    # (t, mid_defl, phi, phi_dot, phi_ddot, psi, psi_dot) of the last 2.5 s.
    "states": [list(d) for d in state["defl"] if d[0] > t_end - 2.5],
})
node.destroy_node()
rclpy.shutdown()
