"""``phi``: the robot-side preprocessing node. Raw state topics in, φ(state) out.

Loads an exported interface (.py from a run), assembles one frame per step from the
task's raw topics (``limen.rosio.bags`` names them; stamped messages by their step stamp,
``limen.robot.phi``), applies φ compiled ahead of time for one frame and publishes the
observation with the frame's stamp; with ``policy`` set it also runs the exported
policy and publishes its action (same stamp; discrete actions drawn as ``limen.jobs.rollout``
draws them for ``seed``). Bad input is counted and dropped with a
throttled warning; the node keeps running. Callbacks run on rclpy's EventsExecutor
(``executor:=events``, the default) where it exists: the wait-set executor costs
tens of microseconds per message, and a Go1 frame is 15 messages.
"""

from __future__ import annotations

import os
import time
from collections import deque

# One BLAS thread: the policy's small matmuls gain nothing from more, and a second
# thread spin-waiting costs a loaded core (set before NumPy loads OpenBLAS).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import (Float32MultiArray, Float64MultiArray,  # noqa: E402
                          Int32MultiArray, String)

from limen.rosio import cdr, cdr_decode  # noqa: E402
from limen_ros._common import STATUS, STREAM_QOS, run, to_msg  # noqa: E402


class Phi(Node):
    def __init__(self):
        super().__init__("limen_phi")
        import jax
        jax.config.update("jax_platforms", "cpu")

        from limen.rosio.bags import JOINT_FIELDS, raw_field_topic, task_raw_fields, topic
        from limen.robot.phi import FrameAssembler, FramePhi
        from limen.core.task import load_task

        p = {name: self.declare_parameter(name, default).value for name, default in [
            ("task", "gridworld-easy"), ("interface", ""), ("policy", ""), ("obs_topic", ""),
            ("max_skew_s", 0.5), ("warn_period_s", 2.0), ("sync", "stamp"),
            ("executor", "events"), ("sample", "auto"), ("seed", 0), ("input", "fields"),
            ("rt_priority", 0), ("observe", "sim")]}
        if not p["interface"]:
            raise SystemExit("phi: set -p interface:=runs/NAME/best_interface.py")
        if p["sync"] not in ("stamp", "arrival"):
            raise SystemExit(f"phi: sync must be stamp or arrival, not {p['sync']!r}")
        if p["input"] not in ("fields", "frame"):
            raise SystemExit(f"phi: input must be fields or frame, not {p['input']!r}")
        self.executor_kind = p["executor"]
        if p["rt_priority"] > 0:  # the callbacks' thread on SCHED_FIFO, as control loops run
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(p["rt_priority"]))
            except (OSError, AttributeError) as e:
                self.get_logger().warning(f"rt_priority refused ({e}): normal scheduling")
        if p["observe"] not in ("sim", "robot"):
            raise SystemExit(f"phi: observe must be sim or robot, not {p['observe']!r}")
        self.robot = p["observe"] == "robot"
        task = load_task(p["task"], p["observe"])
        self.use_stamps = p["sync"] == "stamp"
        if self.robot:  # the robot's own messages in: limen_ros.robot_input
            from limen_ros.robot_input import RobotInput
            self.input = RobotInput(self, task, p)
            self.assembler, self.phi = self.input.assembler, self.input.phi
            self.fields = self.assembler.fields
        else:
            self.fields = task_raw_fields(task)
            self.assembler = FrameAssembler(self.fields, p["max_skew_s"])
            self.phi = FramePhi(p["interface"], task, self.assembler.layout)
        self.arrays_stamped = False  # did the last raw array carry a stamp?
        self.policy = self._load_policy(p["policy"]) if p["policy"] else None
        # discrete actions drawn from the policy, one draw per frame, as limen.jobs.rollout does
        # for the same seed (sample:=auto: for discrete tasks)
        sample = task.discrete if p["sample"] == "auto" else p["sample"] in ("true", "1", True)
        self.rng = np.random.default_rng(p["seed"]) if sample else None
        self.warn_period_s = p["warn_period_s"]
        self.last_warn = 0.0
        self.pub_obs = self.create_publisher(
            Float32MultiArray, p["obs_topic"] or topic(task.name, "obs"), STREAM_QOS)
        self.pub_act = self.create_publisher(Float32MultiArray, topic(task.name, "phi_action"),
                                             STREAM_QOS)
        self.pub_status = self.create_publisher(String, STATUS + "/phi", 10)
        # raw=True: the callbacks get CDR bytes and decode them (limen.rosio.cdr_decode), far
        # cheaper than rclpy's message objects
        if self.robot:
            pass  # RobotInput subscribed to the robot's topics
        elif p["input"] == "frame":  # one message a step (limen.rosio.raw_frame)
            from limen.rosio.raw_frame import TOPIC, FrameReader
            self.reader = FrameReader(self.assembler.layout)
            self.create_subscription(Float64MultiArray, topic(task.name, TOPIC), self._on_frame,
                                     STREAM_QOS, raw=True)
        elif "qpos" in self.fields:
            self.create_subscription(JointState, raw_field_topic(task.name, "qpos"),
                                     self._on_joints, STREAM_QOS, raw=True)
        for name, (_, dtype) in self.fields.items():
            if name in JOINT_FIELDS or p["input"] == "frame" or self.robot:
                continue
            kind, wire = (Float64MultiArray, "d") if dtype.kind == "f" else (Int32MultiArray, "i")
            self.create_subscription(kind, raw_field_topic(task.name, name),
                                     lambda b, n=name, w=wire: self._on_array(n, b, w),
                                     STREAM_QOS, raw=True)
        self.create_timer(1.0, lambda: self.pub_status.publish(
            to_msg({"type": "phi", **self.assembler.counts})))
        self.latency = deque(maxlen=10000)  # completing field received -> published, s
        self.get_logger().info(f"phi for {task.name}: {len(self.fields)} raw fields")

    @staticmethod
    def _load_policy(path):
        from limen.training.policy import load_policy  # a run's policies/<id>/ (NumPy only)
        return load_policy(path)

    def _undecodable(self, why):
        self.assembler.counts["undecodable"] = self.assembler.counts.get("undecodable", 0) + 1
        self._warn(why)

    def _on_array(self, name, data: bytes, wire: str):
        try:
            values, stamp = cdr_decode.multiarray(data, wire)
        except ValueError as e:
            return self._undecodable(f"{name}: {e}")
        self.arrays_stamped = stamp is not None
        self._on_field(name, values, stamp if self.use_stamps else None)

    def _on_joints(self, data: bytes):
        try:
            qpos, qvel, stamp = cdr_decode.joint_state(data)
        except ValueError as e:
            return self._undecodable(f"joint_states: {e}")
        # a JointState is stamped by its driver anyway: it joins by stamp only when the
        # arrays are stamped too (a bag replay's are not)
        stamp = stamp if self.use_stamps and self.arrays_stamped else None
        self._on_field("qpos", qpos, stamp)
        if "qvel" in self.fields:
            self._on_field("qvel", qvel, stamp)

    def _warn(self, why):
        now = time.monotonic()
        if now - self.last_warn >= self.warn_period_s:
            self.last_warn = now
            self.get_logger().warning(f"dropped input ({why}); counts {self.assembler.counts}")

    def _on_frame(self, data: bytes):
        t0, counts = time.perf_counter(), self.assembler.counts
        try:
            buffers, stamp = self.reader.read(data)
        except ValueError as e:
            key = "nonfinite" if "NaN" in str(e) else "undecodable"
            counts[key] = counts.get(key, 0) + 1
            return self._warn(f"raw_frame: {e}")
        frame, why = self.assembler.add_frame(buffers, stamp)
        if frame is None:
            return self._warn(why)
        self._emit(frame.buffers, frame.stamp, t0)

    def _on_field(self, name, data, stamp=None):
        t0 = time.perf_counter()
        frame, why = self.assembler.add(name, data, time.monotonic(), stamp)
        if why:
            self._warn(why)
        if frame is not None:
            self._emit(frame.buffers, frame.stamp, t0)

    def _emit(self, buffers, stamp, t0):
        try:
            obs = self.phi(buffers, self.input.last_action) if self.robot else self.phi(buffers)
        except Exception as e:  # φ failing on odd (but well-formed) input: drop the frame
            self.assembler.counts["phi_error"] = self.assembler.counts.get("phi_error", 0) + 1
            self._warn(f"φ raised {type(e).__name__}: {e}")
            return
        self.pub_obs.publish(cdr.multiarray("obs", obs, np.float32, stamp))
        if self.policy is not None:
            act = self.policy.act(obs, self.rng) if self.rng is not None else self.policy.act(obs)
            act = np.asarray(act, np.float32).reshape(-1)
            self.pub_act.publish(cdr.multiarray("action", act, np.float32, stamp))
            if self.robot:  # the node-supplied sensor of the next frame: the action it sent
                self.input.sent(act)
        self.latency.append(time.perf_counter() - t0)


def main(args=None):
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before the node's JAX work (limen/training/cpu_linalg.py)
    return run(Phi, args, events=lambda node: node.executor_kind == "events")


if __name__ == "__main__":
    main()
