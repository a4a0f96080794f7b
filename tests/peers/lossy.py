"""A PI speed controller through DDS on a degraded network (the caller's
namespace drops a share of the UDP datagrams and shapes the rate:
tests/peers/lossy-net.sh), and what it sees.

The controller (rclpy, Fast DDS) answers every joint_states with a
torque_command, K_p = 0.1 N m s/rad and K_i = 2 N m/rad toward SETPOINT
rad/s, for RUN_S seconds of the node's simulated time after the first
state. Then it stops commanding until /diagnostics reports the watchdog
tripped, and once the states show the command zeroed it commands again
until /diagnostics reports the watchdog ok. The time from the state its
last command answered to the first state without a command is the
watchdog's, as the node applied it.

Meanwhile it checks its reliable readers of joint_states and
mechanism_state: stamps strictly increasing (in order, no duplicates),
how many arrived against how many ticks the stamps span, and the worst
gap between consecutive stamps. Prints one JSON object.

With QOS `best_effort` its readers of joint_states and mechanism_state
take ROS's sensor-data profile (best effort, keep last 5) instead of the
default (reliable, keep last 10).

usage: lossy.py SETPOINT RUN_S [reliable|best_effort]
"""
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from diagnostic_msgs.msg import DiagnosticArray
from flexcrank_msgs.msg import MechanismState
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from common import emit, spin_until

SETPOINT = float(sys.argv[1])
RUN_S = float(sys.argv[2])
QOS = sys.argv[3] if len(sys.argv) > 3 else "reliable"
if QOS not in ("reliable", "best_effort"):
    sys.exit(f"lossy.py: QOS must be reliable or best_effort, not {QOS!r}")
STATE_QOS = 10 if QOS == "reliable" else qos_profile_sensor_data
KP, KI = 0.1, 2.0
TICK = 1e-3

rclpy.init()
node = Node("lossy_controller")
pub = node.create_publisher(Float64, "/torque_command", 10)


def stamp(m):
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


class Stream:
    """Order, duplicates and gaps of one reliable topic."""

    def __init__(self):
        self.first = self.last = None
        self.n = 0
        self.out_of_order = 0
        self.duplicates = 0
        self.worst_gap = 0.0
        # The longest wait between two callbacks on this process's clock:
        # a stamp gap as long as this one is the controller (the host) not
        # running, not the network losing samples.
        self.wall_prev = None
        self.worst_wait = 0.0

    def add(self, t):
        now = time.monotonic()
        if self.wall_prev is not None:
            self.worst_wait = max(self.worst_wait, now - self.wall_prev)
        self.wall_prev = now
        if self.last is not None:
            if t == self.last:
                self.duplicates += 1
                return
            if t < self.last:
                self.out_of_order += 1
                return
            self.worst_gap = max(self.worst_gap, t - self.last)
        else:
            self.first = t
        self.last = t
        self.n += 1

    def report(self):
        span = 0 if self.first is None else round((self.last - self.first) / TICK) + 1
        return {"received": self.n, "ticks_spanned": span, "out_of_order": self.out_of_order,
                "duplicates": self.duplicates, "worst_gap_s": self.worst_gap,
                "worst_wait_s": self.worst_wait}


js, ms = Stream(), Stream()
st = {"phase": "run", "t0": None, "integral": 0.0, "t_prev": None, "speeds": [],
      "accel_max": 0.0, "rates": [], "rtf": [], "levels": [], "watchdog": [],
      "last_sent": None, "zeroed": None, "resumed": None, "done": False, "reports": 0}


def on_joints(m):
    t, w = stamp(m), m.velocity[0]
    js.add(t)
    if st["t0"] is None:
        st["t0"] = t
    if st["phase"] == "silent":
        return
    e = SETPOINT - w
    if st["t_prev"] is not None:
        st["integral"] += e * (t - st["t_prev"])
    st["t_prev"] = t
    pub.publish(Float64(data=KP * e + KI * st["integral"]))
    if st["phase"] == "run":
        st["speeds"].append((t - st["t0"], w))
        if t - st["t0"] >= RUN_S:
            st["phase"] = "silent"
            st["last_sent"] = t


def on_state(m):
    t = stamp(m)
    ms.add(t)
    if st["t0"] is not None and t - st["t0"] > 1.0 and st["phase"] == "run":
        st["accel_max"] = max(st["accel_max"], abs(m.crank_acceleration))
    if st["phase"] == "silent" and m.torque_command == 0.0 and st["zeroed"] is None:
        st["zeroed"] = t
    if st["phase"] == "resume" and st["resumed"] is None and m.torque_command != 0.0:
        st["resumed"] = t


def on_diag(m):
    d = {kv.key: kv.value for s in m.status for kv in s.values}
    st["reports"] += 1
    if st["reports"] > 1:
        st["rates"].append(float(d.get("tick_rate_hz", "nan")))
        st["rtf"].append(float(d.get("real_time_factor", "nan")))
    st["levels"].append(m.status[0].level)
    st["watchdog"].append((st["phase"], d.get("watchdog")))
    if st["phase"] == "silent" and d.get("watchdog") == "tripped" and st["zeroed"] is not None:
        st["phase"] = "resume"
        st["t_prev"] = None
    elif st["phase"] == "resume" and d.get("watchdog") == "ok" and st["resumed"] is not None:
        st["done"] = True


node.create_subscription(JointState, "/joint_states", on_joints, STATE_QOS)
node.create_subscription(MechanismState, "/mechanism_state", on_state, STATE_QOS)
node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
spin_until(node, lambda: st["done"], 60.0 + 3 * RUN_S)

settled = [w for (t, w) in st["speeds"] if t > RUN_S / 2]
emit({
    "done": st["done"],
    "joint_states": js.report(),
    "mechanism_state": ms.report(),
    "speed_band": [min(settled), max(settled)] if settled else None,
    "accel_max": st["accel_max"],
    "tick_rate_min": min(st["rates"]) if st["rates"] else None,
    "rtf_min": min(st["rtf"]) if st["rtf"] else None,
    # From the state the last command answered to the first state without
    # a command: command_timeout, less the commands lost at the end, plus
    # the last command's trip to the node.
    "watchdog_after_s": (st["zeroed"] - st["last_sent"])
    if st["zeroed"] is not None and st["last_sent"] is not None else None,
    "resumed": st["resumed"] is not None,
    "watchdog_reports": st["watchdog"],
})
