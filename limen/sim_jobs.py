"""What a ``sim`` node does with a job it was granted: the same evaluator as the CLI, or a
rollout of the trained policy written as a bag. Plain Python; the node only wires it."""

from __future__ import annotations

import json
import time
from pathlib import Path

from limen.sandbox import Limits, Worker

EVALUATE_KEYS = ("task", "observation", "reward", "budget", "ppo", "seed")


def evaluate(payload: dict, worker: Worker) -> dict:
    """``limen.evolve:evaluate_job`` in the sandbox, exactly as ``Evolution`` runs it."""
    out = worker.run("limen.evolve:evaluate_job", {k: payload[k] for k in EVALUATE_KEYS},
                     limits=Limits(payload.get("seconds", 900.0), payload.get("memory_mb", 8192)))
    if out.ok:
        return out.value
    return {"ok": False, "stage": "sandbox", "error": out.error, "trace": out.trace,
            "failure": out.kind, "timings": {"total_s": out.seconds}}


def rollout(payload: dict, worker: Worker, out_dir: str | None = None, on_step=None) -> dict:
    """Train the candidate's policy, roll out one episode, write it as a bag under
    ``<run_dir>/bags/<candidate>-<n>`` (and the actor under ``policies/``)."""
    from limen.bags import Trajectory, write_bag
    from limen.task import load_task

    task = load_task(payload["task"])
    if not hasattr(task, "raw_from_state"):  # MuJoCo: the native rollout (limen.rollout)
        raise NotImplementedError(
            f"task {task.name}: rollouts of non-JAX tasks need limen.rollout and a saved "
            "policy (limen.policy); not wired in this node yet")
    out = worker.run("limen.grid_rollout:rollout_job", {k: payload[k] for k in EVALUATE_KEYS},
                     limits=Limits(payload.get("seconds", 900.0), payload.get("memory_mb", 8192)))
    if not out.ok:
        return {"ok": False, "error": out.error, "failure": out.kind}
    v = out.value
    root = Path(out_dir or payload["run_dir"])
    cid = payload["id"]
    n = 0
    while (root / "bags" / f"{cid}-{n}").exists():
        n += 1
    bag = root / "bags" / f"{cid}-{n}"
    from limen.grid_rollout import save_actor

    policy = save_actor(root / "policies" / f"{cid}.npz", v["actor"])
    traj = Trajectory(v["raw"], v["obs"], v["action"], v["reward"], v["success"],
                      {"candidate": cid, "fitness": payload.get("fitness", ""),
                       "interface": f"code/{cid}.py"})
    write_bag(bag, traj, task.name, dt=payload.get("dt", 0.05),
              start_ns=time.time_ns())
    if on_step is not None:
        on_step(traj, task.name)
    return {"ok": True, "candidate": cid, "success": traj.success, "steps": traj.steps,
            "bag": str(bag), "policy": str(policy)}


def describe(result: dict) -> str:
    return json.dumps({k: result.get(k) for k in ("ok", "fitness", "success", "stage", "error")})
