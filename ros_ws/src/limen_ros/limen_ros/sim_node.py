"""``sim``: claims candidates from ``evolve``, trains and scores them, returns results.

Several sim nodes share the candidate stream (``limen.evolution.distributed.Claimant``), and one
node may hold several claimants (``workers``, or ``devices`` × ``workers_per_device``),
each with its own sandboxed worker. Work runs in threads (into the worker processes) so
the node keeps heartbeating. For a rollout job it also publishes the trajectory per step
(raw arrays stamped with their step, ``limen.rosio.stamps``). With ``control:=external`` it
claims nothing and instead steps one episode on the actions a robot-side policy
publishes, at ``rate`` Hz or in lockstep (``external_control.py``).
"""

from __future__ import annotations

import os
import queue
import socket
import threading
import time

from rclpy.node import Node
from std_msgs.msg import String

from limen_ros._common import (CANDIDATES, CLAIM_QOS, CLAIMS, PROTOCOL_QOS, RESULTS,
                               STREAM_QOS, from_msg, run, to_msg)


class Slot:
    """One claimant and its sandboxed worker: a node with several evaluates that many
    candidates at once (several per GPU, as ``limen evolve --workers-per-device``)."""

    def __init__(self, name: str, env: dict):
        from limen.evolution.distributed import Claimant
        from limen.safety.sandbox import Worker
        from limen.core.task import worker_env

        self.claimant = Claimant(name)
        self.worker = Worker(env=worker_env(None, env))
        self.claimed_at = 0.0


class Sim(Node):
    def __init__(self):
        super().__init__("limen_sim", use_global_arguments=True)
        import jax
        jax.config.update("jax_platforms", "cpu")  # training happens in the workers

        from limen.evolution.parallel import worker_envs

        p = {name: self.declare_parameter(name, default).value for name, default in [
            ("task", ""), ("name", f"sim-{socket.gethostname()}-{os.getpid()}"),
            ("heartbeat_s", 1.0), ("claim_timeout_s", 5.0), ("out", ""), ("publish", True),
            ("rate", 0.0), ("workers", 1), ("devices", ""), ("workers_per_device", 1),
            # control:=external steps one episode on published actions (external_control.py)
            ("control", "jobs"), ("seed", 0), ("steps", 0), ("action_topic", ""),
            ("resend_s", 0.5), ("interface", ""), ("raw_frame", False), ("observe", "sim")]}
        self.p = p
        self.slots = []
        if p["control"] == "external":
            from limen_ros.external_control import ExternalControl
            self.external = ExternalControl(self, p)
            return
        if p["control"] != "jobs":
            raise SystemExit(f"sim: control must be jobs or external, not {p['control']!r}")
        envs = worker_envs([d for d in p["devices"].split(",") if d], p["workers"],
                           p["workers_per_device"])
        names = [p["name"]] if len(envs) == 1 else [f"{p['name']}/{i}" for i in range(len(envs))]
        self.slots = [Slot(n, env) for n, env in zip(names, envs)]
        self.pub_claims = self.create_publisher(String, CLAIMS, CLAIM_QOS)
        self.pub_results = self.create_publisher(String, RESULTS, PROTOCOL_QOS)
        self.create_subscription(String, CANDIDATES, self._on_candidates, PROTOCOL_QOS)
        self.outbox: queue.Queue = queue.Queue()
        self.stream_pubs: dict = {}
        self.stream_lock = threading.Lock()  # slots may stream rollouts at once
        self.malformed = 0
        self.create_timer(p["heartbeat_s"], self._heartbeat)
        self.create_timer(0.1, self._drain)
        self.get_logger().info(f"{p['name']} ready (task {p['task'] or 'any'}, "
                               f"{len(self.slots)} worker{'s' * (len(self.slots) > 1)})")

    def _claim(self, slot: Slot, msg):
        if msg:
            slot.claimed_at = time.monotonic()
            self.pub_claims.publish(to_msg(msg))

    def _on_candidates(self, msg):
        m = from_msg(msg)
        try:
            self._handle(m)
        except (KeyError, TypeError, AttributeError, ValueError) as e:
            m = None
            why = f"{type(e).__name__}: {e}"
        else:
            why = "not a protocol message"
        if m is None or "job" not in m:  # counted and dropped; the node stays up
            self.malformed += 1
            self.get_logger().warning(f"dropped a malformed message ({self.malformed} so far; "
                                      f"{why}): {msg.data[:80]!r}", throttle_duration_sec=5.0)

    def _handle(self, m):
        if m is None or "job" not in m:
            return
        kind = m["type"]
        for slot in self.slots:
            c = slot.claimant
            if kind == "offer":
                if self.p["task"] and m["payload"].get("task") != self.p["task"]:
                    return
                self._claim(slot, c.on_offer(m))
            elif kind == "grant":
                start, nxt = c.on_grant(m)
                if start:
                    self.get_logger().info(f"evaluating {start['job']} ({c.node})")
                    threading.Thread(target=self._work, args=(slot, start), daemon=True).start()
                self._claim(slot, nxt)
            elif kind == "done":
                self._claim(slot, c.on_done(m))

    def _work(self, slot: Slot, job):
        from limen.jobs import sim as sim_jobs

        payload = job["payload"]
        try:
            if payload.get("kind") == "rollout":
                result = sim_jobs.rollout(payload, slot.worker, self.p["out"] or None,
                                          self._stream if self.p["publish"] else None)
            else:
                result = sim_jobs.evaluate(payload, slot.worker)
        except Exception as e:  # a failed job is a result, the node goes on
            result = {"ok": False, "stage": "sim", "error": f"{type(e).__name__}: {e}",
                      "failure": "error"}
        self.outbox.put((slot, job["job"], result))

    def _stream(self, traj, task):
        """Publish the rollout per step on its topics: the same CDR bytes as the bag."""
        import importlib

        from limen.rosio.bags import Encoder

        enc = Encoder(task, traj.raw.keys())
        if traj.sensed is not None:  # robot mode: the robot's messages, the privileged apart
            from limen.rosio.robot_bags import RobotEncoder
            from limen.core.task import load_task
            enc = RobotEncoder(load_task(task, "robot"), list(traj.raw), time.time_ns())
        for i in range(traj.steps):
            for topic, msgtype, data in enc.step(traj, i, time.time_ns(), stamped=True):
                with self.stream_lock:
                    if topic not in self.stream_pubs:
                        pkg, _, name = msgtype.split("/")
                        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
                        self.stream_pubs[topic] = self.create_publisher(cls, topic, STREAM_QOS)
                self.stream_pubs[topic].publish(data)
            if self.p["rate"] > 0:
                time.sleep(1.0 / self.p["rate"])

    def _heartbeat(self):
        for slot in self.slots:
            c = slot.claimant
            if c.busy:
                self.pub_claims.publish(to_msg({"type": "heartbeat", "job": c.busy,
                                                "node": c.node}))
            elif (c.claiming and
                  time.monotonic() - slot.claimed_at > self.p["claim_timeout_s"]):
                self._claim(slot, c.on_claim_lost())

    def _drain(self):
        from limen.jobs.sim import describe

        while not self.outbox.empty():
            slot, job, result = self.outbox.get()
            self.pub_results.publish(to_msg({"type": "result", "job": job,
                                             "node": slot.claimant.node, "result": result}))
            self.get_logger().info(f"{job} done: {describe(result)}")
            self._claim(slot, slot.claimant.finish(job))

    def close(self):
        for slot in self.slots:
            slot.worker.close()


def main(args=None):
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before the node's JAX work (limen/training/cpu_linalg.py)
    return run(Sim, args)


if __name__ == "__main__":
    main()
