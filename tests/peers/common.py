"""Helpers shared by the rclpy test peers: spin until a condition, JSON out."""
import json
import sys
import time

import rclpy


def spin_until(node, cond, timeout):
    """Spins `node` until cond() is true or `timeout` seconds pass; returns cond()."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        rclpy.spin_once(node, timeout_sec=0.005)
    return cond()


def call(node, client, request, timeout=5.0):
    """Calls a service and waits for the answer (None on timeout)."""
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    fut = client.call_async(request)
    spin_until(node, fut.done, timeout)
    return fut.result() if fut.done() else None


def emit(result):
    """The peer's verdict: one JSON line on stdout, read by the Rust test."""
    print(json.dumps(result), flush=True)
    sys.stdout.flush()
