"""One interface trained and scored, as ``limen eval`` asks: in a sandboxed worker (or, with
``sandbox=False``, here), then optionally re-read at the 1x budget (``longer``) and rolled
out in native MuJoCo (``transfer``). The CLI builds an :class:`EvalRequest` and prints
what :func:`evaluate_one` returns; nothing here prints."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from limen.core.results import EvalResult
from limen.core.task import load_task, worker_env
from limen.jobs.evaluate import EVALUATE, EvalJob
from limen.core.interface import Interface
from limen.safety.sandbox import Limits, Worker

FRESH_SEEDS = 1000  # --longer trains on key(seed + this): seeds no run of seed < 1000 used
TRANSFER = "limen.jobs.transfer:transfer_job"


class SandboxFailure(RuntimeError):
    """The worker died, ran out of time or memory: no result to read (``kind`` says which)."""

    def __init__(self, kind: str, error: str):
        super().__init__(f"training failed in the sandbox ({kind}): {error}")
        self.kind = kind


@dataclass
class EvalRequest:
    task: str
    observation: str  # the interface file's text (φ, and R unless ``reward`` is its own)
    reward: str
    budget: dict = field(default_factory=dict)  # overrides of the task's Budget
    ppo: dict = field(default_factory=dict)  # PPO overrides (a preset's resolved)
    seed: int = 0
    observe: str = "sim"
    policy: str | None = None  # keep the best seed's bundle there
    checkpoint: str | None = None  # save the training there, go on from it
    longer: float | None = None  # re-train at this factor x the budget, fresh seeds
    transfer: int | None = None  # then roll the policy this many native episodes
    sandbox: bool = True
    seconds: float = 900.0
    memory_mb: int = 8192


@dataclass
class EvalPlan:
    """A checked request: the task, the job to run, and what reads its result."""

    task: object
    job: EvalJob
    budget: object  # the Budget trained at
    budget_1x: object | None  # --longer: the budget it is read back at
    request: EvalRequest

    def describe_rounding(self) -> list[str]:
        """The budget as it trains, where chunk rounding changes it (training/plan.py)."""
        from limen.training.config import config_for
        from limen.training.plan import rounding

        return rounding(self.budget, config_for(self.task, **self.job.ppo).rollouts_per_update)

    def describe_longer(self) -> str | None:
        r = self.request
        if r.longer is None:
            return None
        return (f"re-training at {r.longer:g}x the budget ({self.budget.full_steps:,} steps "
                f"per seed) on fresh seeds: jax.random.split(jax.random.key({self.job.seed}), "
                f"{self.budget.seeds}) (the run's were key({r.seed}))")


def plan_eval(r: EvalRequest) -> EvalPlan:
    """Check ``r`` before anything trains; ValueError says what is wrong with it."""
    task = load_task(r.task, r.observe)
    budget = task.budget._replace(**r.budget)
    if why := budget.gate_error(task):
        raise ValueError(why)
    overrides, seed, budget_1x = r.budget, r.seed, None
    if r.longer is not None:
        if r.longer <= 0:
            raise ValueError("--longer needs a factor above 0")
        budget_1x, budget = budget, budget.longer(r.longer)
        overrides, seed = budget._asdict(), r.seed + FRESH_SEEDS
    if r.transfer is not None and task.native is None:
        raise ValueError(f"--transfer: task {task.name} has no native simulator")
    if r.transfer is not None and r.transfer < 1:
        raise ValueError("--transfer needs at least 1 episode")
    policy_dir = str(Path(r.policy).resolve()) if r.policy else None
    if r.transfer is not None and policy_dir is None:  # the rollouts need the policy
        policy_dir = tempfile.mkdtemp(prefix="limen-transfer-")
    checkpoint_dir = str(Path(r.checkpoint).resolve()) if r.checkpoint else None
    job = EvalJob(r.task, r.observation, r.reward, overrides, r.ppo, seed, r.observe,
                  policy_dir=policy_dir, checkpoint_dir=checkpoint_dir)
    return EvalPlan(task, job, budget, budget_1x, r)


def evaluate_one(plan: EvalPlan, on_progress=None) -> EvalResult:
    """Train and score the plan's job; the result, hacking annotated, with ``transfer``
    and ``at_budget`` where asked. SandboxFailure when the worker gives no result."""
    from limen.training.hacking import annotate

    r = plan.request
    result = _in_worker(plan, on_progress) if r.sandbox else _here(plan, on_progress)
    annotate(result)
    moved = result.transfer
    if r.policy and moved and "success" in moved:  # kept with the bundle, as limen transfer does
        from limen.jobs.transfer import keep

        keep(r.policy, moved, plan.task.name, max(result.per_seed) if result.per_seed else None)
    if plan.budget_1x is not None and result.ok:
        from limen.training.config import config_for
        from limen.training.evaluate import read_at_budget

        read_at_budget(result, plan.budget_1x, plan.budget, config_for(plan.task, **r.ppo))
    return result


def _in_worker(plan: EvalPlan, on_progress) -> EvalResult:
    r, job = plan.request, plan.job
    with Worker(Limits(r.seconds, r.memory_mb), env=worker_env(plan.task)) as w:
        out = w.run(EVALUATE, job.to_json(), on_progress=on_progress)
        if out.ok and r.transfer is not None and out.value.get("policy"):
            moved = w.run(TRANSFER, {"task": job.task, "observation": job.observation,
                                     "reward": job.reward, "policy_dir": out.value["policy"],
                                     "episodes": r.transfer, "observe": job.observe})
            out.value["transfer"] = moved.value if moved.ok else {
                "ok": False, "error": moved.error}
    if not out.ok:
        raise SandboxFailure(out.kind, out.error)
    return EvalResult.from_json(out.value)


def _here(plan: EvalPlan, on_progress) -> EvalResult:
    """``--no-sandbox``: trained in this process (the candidate is still traced behind the
    wall, limen/safety/graphs.py)."""
    from limen.training.config import config_for
    from limen.training.evaluate import evaluate_interface

    r, job = plan.request, plan.job
    interface = Interface(job.observation, job.reward)
    result = evaluate_interface(plan.task, interface, plan.budget,
                                config_for(plan.task, **job.ppo), seed=job.seed,
                                policy_dir=job.policy_dir, progress=on_progress,
                                checkpoint_dir=job.checkpoint_dir)
    if r.transfer is not None and result.policy:
        from limen.jobs.transfer import transfer
        from limen.training.policy import load_policy

        result.transfer = transfer(plan.task, interface, load_policy(result.policy), r.transfer)
    return result
