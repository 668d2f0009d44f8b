"""``replay``: plays a LIMEN bag back onto its topics, at the recorded rate times ``rate``
(0: as fast as possible), so ``phi`` can be tested against recorded data."""

from __future__ import annotations

import importlib
import time

from rclpy.node import Node

from limen_ros._common import STREAM_QOS, run


class Replay(Node):
    def __init__(self):
        super().__init__("limen_replay")
        p = {name: self.declare_parameter(name, default).value for name, default in [
            ("bag", ""), ("rate", 1.0), ("exclude", ""), ("start_delay_s", 1.0), ("loop", False),
            ("wait_subscribers_s", 10.0)]}
        if not p["bag"]:
            raise SystemExit("replay: set -p bag:=runs/NAME/bags/c0003-0")
        self.p = p
        self.exclude = {s for s in p["exclude"].split(",") if s}
        self.pubs = {}
        self.done = False
        self.sent = 0
        self.create_timer(p["start_delay_s"], self._play)  # let subscribers match first

    def _skip(self, topic):
        return topic.rsplit("/", 1)[-1] in self.exclude or topic in self.exclude

    def _play(self):
        from rosbags.rosbag2 import Reader

        if self.done:
            return
        with Reader(self.p["bag"]) as reader:
            for conn in reader.connections:
                if not self._skip(conn.topic):
                    pkg, _, name = conn.msgtype.split("/")
                    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
                    self.pubs[conn.topic] = self.create_publisher(cls, conn.topic, STREAM_QOS)
            # Messages sent before a subscriber has matched are lost: wait (bounded) until
            # every topic has one, as discovery now and then takes seconds.
            deadline = time.monotonic() + self.p["wait_subscribers_s"]
            while time.monotonic() < deadline and any(
                    pub.get_subscription_count() == 0 for pub in self.pubs.values()):
                time.sleep(0.05)
            time.sleep(0.2)
            t_bag0, t_wall0 = None, time.monotonic()
            for conn, stamp, data in reader.messages():
                if conn.topic not in self.pubs:
                    continue
                if self.p["rate"] > 0:
                    t_bag0 = stamp if t_bag0 is None else t_bag0
                    wait = t_wall0 + (stamp - t_bag0) / 1e9 / self.p["rate"] - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                self.pubs[conn.topic].publish(bytes(data))  # CDR as recorded
                self.sent += 1
        self.get_logger().info(f"replayed {self.sent} messages from {self.p['bag']}")
        time.sleep(0.5)  # let reliable delivery finish before exiting
        self.done = not self.p["loop"]


def main(args=None):
    return run(Replay, args)


if __name__ == "__main__":
    main()
