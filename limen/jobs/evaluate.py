"""Evaluating one candidate as a job: what a sandboxed worker runs, for an evolution,
``limen eval`` and a ROS ``sim`` node alike."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from limen.core.archive import Archive
from limen.core.results import EvalResult
from limen.core.task import load_task
from limen.core.interface import Interface
from limen.safety.sandbox import Limits, Worker

EVALUATE = "limen.jobs.evaluate:evaluate_job"  # what a worker runs for an EvalJob


@dataclass
class EvalJob:
    """One candidate's evaluation as data: the arguments of :func:`evaluate_job`. An
    evolution's ``ask`` gives one, ``limen eval`` builds one, a ``sim`` node gets one as
    JSON (``to_json``/``from_json``); :func:`run_job` runs it in a sandboxed worker."""

    task: str
    observation: str
    reward: str
    budget: dict  # overrides of the task's Budget
    ppo: dict  # overrides of PPOConfig (a preset's included)
    seed: int
    observe: str = "sim"
    policy_dir: str | None = None  # keep the best seed's policy bundle there
    checkpoint_dir: str | None = None  # save the training chunk by chunk, take it up there
    longer: dict | None = None  # --fitness robust: go on to 2x in the same job (_go_on)

    def to_json(self) -> dict:
        """The job's arguments as a worker or a sim node gets them: unset options left
        out (the worker's defaults), and sim mode unnamed, as jobs were before modes."""
        out = asdict(self)
        for name in ("policy_dir", "checkpoint_dir", "longer"):
            if out[name] is None:
                del out[name]
        if out["observe"] == "sim":
            del out["observe"]
        return out

    @classmethod
    def from_json(cls, data: dict) -> "EvalJob":
        """The job in ``data`` (a sim's payload holds more: its id, limits, run dir)."""
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})

    def elsewhere(self) -> "EvalJob":
        """The job for another machine: no folders of this one (a sim node keeps a policy
        only for a rollout, and trains from the start)."""
        return replace(self, policy_dir=None, checkpoint_dir=None)


def evaluate_job(task: str, observation: str, reward: str, budget: dict, ppo: dict, seed: int,
                 progress=None, policy_dir: str | None = None, longer: dict | None = None,
                 observe: str = "sim", checkpoint_dir: str | None = None) -> dict:
    """What the sandboxed worker runs for one candidate: its EvalResult as JSON (what
    the worker protocol carries; :func:`run_job` reads it back). ``longer`` (--fitness robust):
    ``factor``, the archive as plain data and ``seconds`` (``Evolution.job``); ``observe``
    the run's observe mode (limen/core/mode.py); ``checkpoint_dir`` where its training
    is saved chunk by chunk, and taken up from after a stop (pending/<id>.train/)."""
    # Imported here: the parent that only sends jobs never loads the trainers.
    from limen.training import cpu_linalg
    from limen.training.config import config_for
    from limen.training.evaluate import evaluate_interface

    cpu_linalg.install()  # the worker's JAX work starts here (limen/training/cpu_linalg.py)
    t = load_task(task, observe)
    cfg = config_for(t, **ppo)
    b = t.budget._replace(**budget)
    return evaluate_interface(t, Interface(observation, reward), b, cfg, seed=seed,
                              progress=progress, policy_dir=policy_dir,
                              go_on=longer and _go_on(b, cfg, **longer),
                              checkpoint_dir=checkpoint_dir).to_json()


def _go_on(budget, cfg, factor: float, obs_edges: list, reward_edges: list, cells: list,
           seconds: float):
    """``evaluate_interface``'s ``go_on`` for a candidate that would enter the archive,
    where the learning rate is constant: the 2x training goes on from the 1x one, in the
    same job, with no second compile and no second 1x. None where it anneals."""
    from limen.training.plan import plan, prefix_checkpoint

    c = prefix_checkpoint(budget, budget.longer(factor), cfg)
    if c is None:
        return None
    archive = Archive(obs_edges, reward_edges)
    archive.cells = {(i, j): {"fitness": f} for i, j, f in cells}
    more = plan(budget.longer(factor), cfg.rollouts_per_update)[0] - c
    return more, lambda result: archive.improves(result.to_json()), seconds


def run_job(worker: Worker, job: EvalJob, limits: Limits | None = None,
            on_progress=None) -> EvalResult:
    """``job`` in the sandboxed ``worker``: its result, or a sandbox failure. A job
    stopped while it went on to 2x keeps the 1x it told before
    (``progress(stage="trained")``), with a failed ``continued``."""
    trained = {}

    def heard(**m):
        if m.get("stage") == "trained":
            trained.update(m["result"])
        elif on_progress is not None:
            on_progress(**m)

    out = worker.run(EVALUATE, job.to_json(), on_progress=heard, limits=limits)
    if not out.ok and trained:
        kept = EvalResult.from_json(trained)
        kept.continued = {"ok": False, "error": out.error}
        return kept
    result = EvalResult.from_json(out.value) if out.ok else EvalResult.failed(
        "sandbox", out.error, out.kind, trace=out.trace, timings={"total_s": out.seconds})
    if out.warmup_s is not None and isinstance(result.timings, dict):
        result.time("warmup_s", out.warmup_s)  # a fresh worker's, not the candidate's
    return result
