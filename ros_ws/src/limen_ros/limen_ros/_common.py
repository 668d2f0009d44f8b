"""What every LIMEN node shares: QoS, JSON-in-String messages, and a clean main loop.

Candidates, claims and results travel as JSON in ``std_msgs/String``: the payload is
source code plus a few numbers, and a custom interface package would have to be
built (rosidl, CMake) on every machine that runs a node, for no gain.
"""

from __future__ import annotations

import json
import signal

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

# Offers and grants must reach a sim that starts late: transient-local keeps them.
PROTOCOL_QOS = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLAIM_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

CANDIDATES, CLAIMS, RESULTS, STATUS = ("/limen/candidates", "/limen/claims", "/limen/results",
                                       "/limen/status")


def to_msg(data: dict) -> String:
    return String(data=json.dumps(data, separators=(",", ":")))


def from_msg(msg: String) -> dict | None:
    try:
        data = json.loads(msg.data)
    except (ValueError, TypeError):
        return None
    return data if isinstance(data, dict) and "type" in data else None


def _executor(node, events):
    """rclpy's EventsExecutor (C++, no wait set rebuilt per message) when asked and
    available, else the default single-threaded one."""
    if events and events(node):
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            node.get_logger().warning("no rclpy.experimental.EventsExecutor here: "
                                      "using the default executor")
        else:
            ex = EventsExecutor()
            ex.add_node(node)
            return ex
    return None


def run(make_node, args=None, events=None) -> int:
    """Init, build the node, spin until it is done or SIGINT/SIGTERM, shut down cleanly.
    ``events(node)`` true: spin on the EventsExecutor."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        ex = _executor(node, events)
        while rclpy.ok() and not getattr(node, "done", False):
            if ex is not None:
                ex.spin_once(timeout_sec=0.1)
            else:
                rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if node is not None:
            close = getattr(node, "close", None)
            if close:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, "exit_code", 0) if node is not None else 1
