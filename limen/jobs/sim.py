"""What a ``sim`` node does with a job it was granted: the same evaluator as the CLI, or a
rollout of the trained policy written as a bag. Plain Python; the node only wires it."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

from limen.jobs.evaluate import EvalJob, evaluate_job, run_job
from limen.safety.sandbox import Limits, Worker


ROLLOUT = "limen.jobs.sim:rollout_job"


def _limits(payload: dict) -> Limits:
    return Limits(payload.get("seconds", 900.0), payload.get("memory_mb", 8192))


def evaluate(payload: dict, worker: Worker) -> dict:
    """``limen.jobs.evaluate:evaluate_job`` in the sandbox, exactly as ``Evolution`` runs it
    (with ``longer``, --fitness robust's archive, where the driver sent one)."""
    return run_job(worker, EvalJob.from_json(payload).elsewhere(), _limits(payload)).to_json()


def rollout_job(task: str, observation: str, reward: str, budget: dict, ppo: dict, seed: int,
                policy_dir: str, progress=None, observe: str = "sim") -> dict:
    """What the sandboxed worker runs for a rollout: train one seed (unless ``policy_dir``
    already holds the candidate's policy), then one episode with :func:`limen.jobs.rollout.rollout`
    (plain MuJoCo for the MuJoCo tasks, the jitted JAX step for gridworlds)."""
    import numpy as np

    from limen.training.policy import load_policy
    from limen.core.interface import Interface
    from limen.jobs.rollout import rollout
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # the worker's JAX work starts here (limen/training/cpu_linalg.py)
    say = progress or (lambda **kw: None)
    if not (Path(policy_dir) / "policy.json").is_file():
        say(stage="train")
        result = evaluate_job(task, observation, reward, {**budget, "seeds": 1}, ppo, seed,
                              policy_dir=policy_dir, observe=observe)
        if not result.get("policy"):
            why = result.get("error") or "; ".join(result.get("notes", []))
            raise RuntimeError(f"training for the rollout failed at {result.get('stage')}: {why}")
    say(stage="rollout")
    t = load_task(task, observe)  # robot mode: φ on the sensor model's readings
    traj = rollout(t, Interface(observation, reward), load_policy(policy_dir), seed=seed)
    return {"raw": {k: np.asarray(v) for k, v in traj.raw.items()}, "obs": traj.obs,
            "sensed": traj.sensed,
            "action": traj.action, "reward": traj.reward, "success": traj.success,
            "metric": {k: (v.item() if hasattr(v, "item") else v) for k, v in traj.metric.items()},
            "ctrl_dt": t.constants.get("CTRL_DT")}


def rollout(payload: dict, worker: Worker, out_dir: str | None = None, on_step=None) -> dict:
    """Roll out the candidate's trained policy (training it first if the run did not keep
    it), write the episode as a bag under ``<run_dir>/bags/<candidate>-<n>``, and hand it to
    ``on_step`` to publish. The policy stays in ``<run_dir>/policies/<candidate>/``."""
    from limen.rosio.bags import Trajectory, write_bag

    root = Path(out_dir or payload["run_dir"])
    cid = payload["id"]
    policy_dir = root / "policies" / cid
    # the evaluation's arguments, its policy kept here; a rollout never goes on to 2x
    job = replace(EvalJob.from_json(payload).elsewhere(), policy_dir=str(policy_dir),
                  longer=None)
    out = worker.run(ROLLOUT, job.to_json(), limits=_limits(payload))
    if not out.ok:
        return {"ok": False, "error": out.error, "failure": out.kind}
    v = out.value
    n = 0
    while (root / "bags" / f"{cid}-{n}").exists():
        n += 1
    bag = root / "bags" / f"{cid}-{n}"
    traj = Trajectory(v["raw"], v["obs"], v["action"], v["reward"], v["success"],
                      {"candidate": cid, "fitness": payload.get("fitness", ""),
                       "interface": f"code/{cid}.py"}, sensed=v.get("sensed"))
    dt = v.get("ctrl_dt") or payload.get("dt", 0.05)  # the worker loaded the task
    write_bag(bag, traj, payload["task"], dt=dt, start_ns=time.time_ns())
    if on_step is not None:
        on_step(traj, payload["task"])
    return {"ok": True, "candidate": cid, "success": traj.success, "steps": traj.steps,
            "bag": str(bag), "policy": str(policy_dir), "metric": v.get("metric", {})}


def describe(result: dict) -> str:
    return json.dumps({k: result.get(k) for k in ("ok", "fitness", "success", "stage", "error")})
