"""A controller that holds a torque until it is killed: publishes
TORQUE on /torque_command at 100 Hz and prints one line once the node's
mechanism_state shows it applied (so that the test knows it drives).

usage: controller.py TORQUE
"""
import sys

import rclpy
from rclpy.node import Node

from flexcrank_msgs.msg import MechanismState
from std_msgs.msg import Float64

TORQUE = float(sys.argv[1])
rclpy.init()
node = Node("crashing_controller")
pub = node.create_publisher(Float64, "/torque_command", 10)
said = {"done": False}


def on_state(m):
    if not said["done"] and m.torque_command == TORQUE:
        said["done"] = True
        print("driving", flush=True)


node.create_subscription(MechanismState, "/mechanism_state", on_state, 10)
node.create_timer(0.01, lambda: pub.publish(Float64(data=TORQUE)))
rclpy.spin(node)
