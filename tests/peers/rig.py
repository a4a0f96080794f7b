"""The rig's instruments seen from rclpy, in lockstep: an open-loop torque
plan, one command per control tick, and everything the node publishes
per tick recorded (joint_states, strain_gauge, mechanism_state), with the
fault services called at planned ticks and /diagnostics kept.

Determinism: samples sent before discovery are lost, so the peer sends
zero torque every 50 ms until a state comes back, lets those commands
drain for two /diagnostics reports, then calls ~/reset (the simulator and
the rig's noise streams back to their start). From then on it answers
the state of tick k with the command of tick k + 1, waiting for that
state before anything else: the node runs the same ticks with the same
commands on every run, whatever the timing of DDS.

Tick k's command: TORQUE_A for k < SWITCH, TORQUE_B after. At tick
INJECT it calls ~/inject_fault with the JSON request INJECT_REQ, at tick
CLEAR ~/clear_faults (every channel); before the run, the bad requests of
BAD (JSON list) once each. A planned call is made between two ticks (the
node waits for the next command), so it takes effect at the next tick.

usage: rig.py TICKS TORQUE_A TORQUE_B SWITCH INJECT INJECT_REQ CLEAR BAD
"""
import json
import sys

import rclpy
from rclpy.node import Node

from diagnostic_msgs.msg import DiagnosticArray
from flexcrank_msgs.msg import MechanismState, RigFault, StrainGauge
from flexcrank_msgs.srv import ClearFaults, InjectFault
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from common import call, emit, spin_until

TICKS = int(sys.argv[1])
TORQUE_A, TORQUE_B, SWITCH = float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
INJECT, INJECT_REQ = int(sys.argv[5]), json.loads(sys.argv[6])
CLEAR, BAD = int(sys.argv[7]), json.loads(sys.argv[8])

rclpy.init()
node = Node("rig_peer")
pub = node.create_publisher(Float64, "/torque_command", 10)
st = {"phase": "start", "diags": 0, "states": {}, "joints": {}, "gauge": {}, "diag": [],
      "faults": []}


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def on_state(m):
    rod = [[n.s, n.axial, n.transverse, n.theta] for n in m.nodes if n.link == "rod"]
    st["states"][ns(m.header.stamp)] = [m.step, m.crank_angle, m.crank_speed, m.torque,
                                        m.torque_command, m.solver_status, rod, m.crank_acceleration]
    if st["phase"] == "start":
        st["phase"] = "drain"


def on_joints(m):
    st["joints"][ns(m.header.stamp)] = [m.position[0], m.velocity[0], m.effort[0]]


def on_gauge(m):
    st["gauge"][ns(m.header.stamp)] = [m.raw, m.voltage, m.strain]


def on_diag(m):
    s = m.status[0]
    kv = {v.key: v.value for v in s.values}
    level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
    st["diag"].append([ns(m.header.stamp), level, s.message,
                       kv.get("rig_faults_active"), kv.get("rig_fault_events")])
    if st["phase"] == "drain":
        st["diags"] += 1


def on_fault(m):
    st["faults"].append([m.step, m.channel, m.kind, m.value, m.duration, m.active, m.cleared,
                         m.origin])


node.create_subscription(MechanismState, "/mechanism_state", on_state, 1000)
node.create_subscription(JointState, "/joint_states", on_joints, 1000)
node.create_subscription(StrainGauge, "/strain_gauge", on_gauge, 1000)
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
node.create_subscription(
    RigFault, "/rig_faults", on_fault,
    QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL))
reset = node.create_client(Trigger, "/flexcrank/reset")
inject = node.create_client(InjectFault, "/flexcrank/inject_fault")
clear = node.create_client(ClearFaults, "/flexcrank/clear_faults")


def kick():
    if st["phase"] == "start":
        pub.publish(Float64(data=0.0))


node.create_timer(0.05, kick)
if not spin_until(node, lambda: st["diags"] >= 2, 30.0):
    emit({"error": f"no start: phase {st['phase']}"})
    sys.exit(1)
st["phase"] = "run"
r = call(node, reset, Trigger.Request())
if r is None or not r.success:
    emit({"error": f"reset failed: {r}"})
    sys.exit(1)
# What the drain left behind is of the old run.
st["states"].clear()
st["joints"].clear()
st["gauge"].clear()
st["faults"].clear()


def request(q):
    return InjectFault.Request(channel=q["channel"], kind=q["kind"], value=float(q["value"]),
                               duration=float(q["duration"]))


bad = []
for q in BAD:
    r = call(node, inject, request(q))
    bad.append([r.success, r.message] if r else None)

calls = {}
period_ns = None
for k in range(1, TICKS + 1):
    if k - 1 == INJECT:
        r = call(node, inject, request(INJECT_REQ))
        calls["inject"] = [r.success, r.message] if r else None
    if k - 1 == CLEAR:
        r = call(node, clear, ClearFaults.Request(channel=""))
        calls["clear"] = [r.success, r.message] if r else None
    pub.publish(Float64(data=TORQUE_A if k < SWITCH else TORQUE_B))
    want = len(st["states"]) + 1
    if not spin_until(node, lambda: len(st["states"]) >= want, 20.0):
        emit({"error": f"no state for tick {k}"})
        sys.exit(1)
# The last readings and a diagnostics report after the last tick.
n_diag = len(st["diag"])
spin_until(node, lambda: len(st["diag"]) > n_diag + 1, 5.0)
emit({
    "states": sorted([[t] + v for t, v in st["states"].items()]),
    "joints": sorted([[t] + v for t, v in st["joints"].items()]),
    "gauge": sorted([[t] + v for t, v in st["gauge"].items()]),
    "diag": st["diag"],
    "faults": st["faults"],
    "bad": bad,
    "calls": calls,
})
node.destroy_node()
rclpy.shutdown()
