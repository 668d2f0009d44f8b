"""``phi``: the robot-side preprocessing node. Raw state topics in, φ(state) out.

Loads an exported interface (.py from a run), assembles one frame from the task's
raw topics (``limen.bags`` names them), applies φ and publishes the observation;
with ``policy`` set it also runs the exported policy and publishes its action. Bad
input is counted and dropped with a throttled warning; the node keeps running.
"""

from __future__ import annotations

import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import (Float32MultiArray, Float64MultiArray, Int32MultiArray,
                          MultiArrayDimension, String)

from limen_ros._common import STATUS, STREAM_QOS, run, to_msg


class Phi(Node):
    def __init__(self):
        super().__init__("limen_phi")
        import jax
        jax.config.update("jax_platforms", "cpu")

        from limen.bags import JOINT_FIELDS, raw_field_topic, task_raw_fields, topic
        from limen.phi import FrameAssembler, load_interface
        from limen.task import load_task

        p = {name: self.declare_parameter(name, default).value for name, default in [
            ("task", "gridworld-easy"), ("interface", ""), ("policy", ""), ("obs_topic", ""),
            ("max_skew_s", 0.5), ("warn_period_s", 2.0)]}
        if not p["interface"]:
            raise SystemExit("phi: set -p interface:=runs/NAME/best_interface.py")
        task = load_task(p["task"])
        self.fields = task_raw_fields(task)
        self.observe = load_interface(p["interface"], task)[0]
        self.assembler = FrameAssembler(self.fields, p["max_skew_s"])
        self.policy = self._load_policy(p["policy"]) if p["policy"] else None
        self.warn_period_s = p["warn_period_s"]
        self.last_warn = 0.0
        self.pub_obs = self.create_publisher(
            Float32MultiArray, p["obs_topic"] or topic(task.name, "obs"), STREAM_QOS)
        self.pub_act = self.create_publisher(Float32MultiArray, topic(task.name, "phi_action"),
                                             STREAM_QOS)
        self.pub_status = self.create_publisher(String, STATUS + "/phi", 10)
        if "qpos" in self.fields:
            self.create_subscription(JointState, raw_field_topic(task.name, "qpos"),
                                     self._on_joints, STREAM_QOS)
        for name, (_, dtype) in self.fields.items():
            if name in JOINT_FIELDS:
                continue
            kind = Float64MultiArray if dtype.kind == "f" else Int32MultiArray
            self.create_subscription(kind, raw_field_topic(task.name, name),
                                     lambda m, n=name: self._on_field(n, m.data), STREAM_QOS)
        self.create_timer(1.0, lambda: self.pub_status.publish(
            to_msg({"type": "phi", **self.assembler.counts})))
        self.latency = []  # receive of the completing field -> publish, seconds
        self.get_logger().info(f"phi for {task.name}: {len(self.fields)} raw fields")

    @staticmethod
    def _load_policy(path):
        from limen.policy import load_policy  # a run's policies/<id>/ (NumPy only)
        return load_policy(path)

    def _on_joints(self, msg):
        self._on_field("qpos", msg.position)
        if "qvel" in self.fields:
            self._on_field("qvel", msg.velocity)

    def _warn(self, why):
        now = time.monotonic()
        if now - self.last_warn >= self.warn_period_s:
            self.last_warn = now
            self.get_logger().warning(f"dropped input ({why}); counts {self.assembler.counts}")

    def _on_field(self, name, data):
        t0 = time.perf_counter()
        frame, why = self.assembler.add(name, np.asarray(data), time.monotonic())
        if why:
            self._warn(why)
        if frame is None:
            return
        try:
            obs = self.observe(frame)
        except Exception as e:  # φ failing on odd (but well-formed) input: drop the frame
            self.assembler.counts["phi_error"] = self.assembler.counts.get("phi_error", 0) + 1
            self._warn(f"φ raised {type(e).__name__}: {e}")
            return
        out = Float32MultiArray(data=obs.tolist())
        out.layout.dim = [MultiArrayDimension(label="obs", size=len(obs), stride=len(obs))]
        self.pub_obs.publish(out)
        if self.policy is not None:
            act = np.asarray(self.policy.act(obs), np.float32).reshape(-1)
            a = Float32MultiArray(data=act.tolist())
            a.layout.dim = [MultiArrayDimension(label="action", size=len(act), stride=len(act))]
            self.pub_act.publish(a)
        self.latency.append(time.perf_counter() - t0)


def main(args=None):
    return run(Phi, args)


if __name__ == "__main__":
    main()
