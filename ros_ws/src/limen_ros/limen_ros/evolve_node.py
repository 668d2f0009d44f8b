"""``evolve``: the evolution loop as a node; sim nodes evaluate its candidates.

The archive and run directory are those of ``limen evolve`` (same Evolution object);
only the evaluation goes out over ROS, through ``limen.evolution.distributed``.
"""

from __future__ import annotations

import json

from rclpy.node import Node
from std_msgs.msg import String

from limen_ros._common import (CANDIDATES, CLAIM_QOS, CLAIMS, PROTOCOL_QOS, RESULTS, STATUS,
                               from_msg, run, to_msg)

BUDGET_INT = ("cascade_steps", "full_steps", "seeds", "num_envs", "num_steps", "eval_episodes",
              "chunks")


def trainer(task: str, ppo: str) -> tuple[dict, dict]:
    """The ``ppo`` parameter as (PPO, budget) overrides: ``ours`` (LIMEN's trainer), a
    preset of the task as ``limen evolve --ppo`` (``paper``), or a JSON object of PPOConfig
    overrides on ours. ValueError when it is none of these."""
    if ppo.lstrip().startswith("{"):
        overrides = json.loads(ppo)
        if not isinstance(overrides, dict):
            raise ValueError(f"ppo: {ppo!r} is not a JSON object")
        return overrides, {}
    from limen.training.config import trainer_preset
    return trainer_preset(task, ppo)


def run_settings(p: dict, store, ppo: dict, budget: dict):
    """The run's Settings: those it was started with (``Settings.resume``, the CLI's rule:
    its iterations may change, its trainer and observe mode may not), else the
    parameters'. ValueError for a bad one."""
    from limen.core.settings import Settings

    if store.exists():
        return Settings.resume(store, {"iterations": p["iterations"],
                                       "observe": p["observe"] or None,
                                       "ppo": None if p["ppo"] == "ours" else ppo})
    llm = {k: p[k] for k in ("model", "base_url") if p[k]}
    return Settings.start({
        "task": p["task"], "mutator": p["mutator"], "iterations": p["iid"] or p["iterations"],
        "seed": p["seed"], "budget": budget, "ppo": ppo, "seconds": p["seconds"],
        "memory_mb": p["memory_mb"], "evolve": p["evolve"], "iid": p["iid"] > 0, "llm": llm,
        "max_cost": p["max_cost"] if p["max_cost"] >= 0 else None,
        "save_policies": p["save_policies"], "fitness": p["fitness"],
        "observe": p["observe"] or "sim"})


class Evolve(Node):
    def __init__(self):
        super().__init__("limen_evolve")
        import jax
        jax.config.update("jax_platforms", "cpu")  # this process only keeps records

        from limen.evolution.distributed import Dispatcher, DistributedEvolution
        from limen.evolution.evolve import Evolution
        from limen.core.store import RunStore

        p = {name: self.declare_parameter(name, default).value for name, default in [
            ("task", "gridworld-easy"), ("iterations", 10), ("mutator", "offline"), ("seed", 0),
            ("out", ""), ("resume", False), ("parallel", 2), ("timeout_s", 10.0),
            ("reoffer_s", 2.0), ("seconds", 900.0), ("memory_mb", 8192), ("rollout", True),
            ("ppo", "ours"), ("cascade_threshold", -1.0), *[(k, -1) for k in BUDGET_INT],
            # LLM mutation, as the CLI's flags (the key comes from the environment)
            ("evolve", "joint"), ("iid", 0), ("max_cost", -1.0), ("model", ""),
            ("base_url", ""), ("save_policies", False), ("fitness", "final"),
            ("observe", "")]}  # "": sim for a new run, the run's own on resume
        if not p["out"]:
            raise SystemExit("evolve: set the run directory: --ros-args -p out:=runs/NAME")
        budget = {k: p[k] for k in (*BUDGET_INT, "cascade_threshold") if p[k] >= 0}
        store = RunStore(p["out"])
        if store.exists() and not p["resume"]:
            raise SystemExit(f"evolve: {p['out']} already holds a run: set -p resume:=true")
        task = store.settings()["task"] if store.exists() else p["task"]
        try:
            ppo, preset_budget = trainer(task, p["ppo"])
        except ValueError as e:  # a preset the task lacks, bad JSON: say so, start nothing
            raise SystemExit(f"evolve: ppo:={p['ppo']}: {e}") from None
        try:
            settings = run_settings(p, store, ppo, {**preset_budget, **budget})
            evo = Evolution(settings, store, on_event=self._event)
        except ValueError as e:  # a bad setting or a missing API key: say so, start nothing
            raise SystemExit(f"evolve: {e}") from None
        self.driver = DistributedEvolution(
            evo, Dispatcher(p["timeout_s"], p["reoffer_s"]), p["parallel"], p["rollout"])
        self.driver.start()
        self.pub = self.create_publisher(String, CANDIDATES, PROTOCOL_QOS)
        self.status_pub = self.create_publisher(String, STATUS, PROTOCOL_QOS)
        self.create_subscription(String, CLAIMS, self._on_claim, CLAIM_QOS)
        self.create_subscription(String, RESULTS, self._on_result, PROTOCOL_QOS)
        self.create_timer(0.2, self._tick)
        self.done = False
        self.malformed = 0  # protocol messages that were not ours: counted, dropped
        self.get_logger().info(f"run {p['out']}: task {settings.task}, "
                               f"{len(evo.records)} of {settings.iterations + 1} done")

    def _event(self, kind, **data):
        if kind == "stop":
            self.get_logger().warning(data["reason"])
        if kind == "done":
            r = data["record"]
            self.get_logger().info(f"{r['id']}: ok={r.get('ok')} fitness={r.get('fitness')} "
                                   f"by {r.get('evaluated_by', 'here')} ({data['status']})")

    def _send(self, msgs):
        for m in msgs:
            if m["type"] == "revoke":
                self.get_logger().warning(f"reassigning {m['job']}: {m['node']} went silent")
            self.pub.publish(to_msg(m))

    def _tick(self):
        self._send(self.driver.pump())
        if self.driver.finished and not self.done:
            self._publish_status()
            self.get_logger().info(f"finished: {json.dumps(self.driver.status()['best'])}")
            self.done = True

    def _on_claim(self, msg):
        m = from_msg(msg)
        if m is None or "job" not in m or "node" not in m:
            self._drop(msg)
            return
        if m["type"] == "claim":
            reply = self.driver.dispatcher.claim(m)
            if reply:
                self._send([reply])
        elif m["type"] == "heartbeat":
            self.driver.dispatcher.heartbeat(m)

    def _on_result(self, msg):
        m = from_msg(msg)
        if m is None or m["type"] != "result" or "job" not in m:
            self._drop(msg)
            return
        if self.driver.on_result(m):
            self._send([{"type": "done", "job": m["job"]}])
            if m["job"].startswith("rollout-"):
                with open(self.driver.evo.store.root / "rollouts.jsonl", "a") as f:
                    f.write(json.dumps(self.driver.rollout_result) + "\n")
            self._publish_status()

    def _drop(self, msg):
        self.malformed += 1
        self.get_logger().warning(f"dropped a malformed protocol message ({self.malformed} so "
                                  f"far): {msg.data[:80]!r}", throttle_duration_sec=5.0)

    def _publish_status(self):
        self.status_pub.publish(to_msg({"type": "status", **self.driver.status(),
                                        "malformed": self.malformed}))


def main(args=None):
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before the node's JAX work (limen/training/cpu_linalg.py)
    return run(Evolve, args)


if __name__ == "__main__":
    main()
