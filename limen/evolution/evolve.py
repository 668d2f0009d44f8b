"""The outer loop: sample a parent, mutate, check, evaluate in the sandbox, insert.

Iteration 0 evaluates the task's default interface, so every run is measured
against it. Each iteration's randomness comes from ``(seed, iteration)`` and the
archive is rebuilt from the stored candidates, so a resumed run continues where
the killed one stopped and never evaluates a finished candidate again.
"""

from __future__ import annotations

import datetime as dt
import os
import random
import time
import traceback
from dataclasses import asdict, dataclass, field

from limen import stop
from limen.evolution.archive import Archive
from limen.training.hacking import annotate
from limen.mutators import MutationContext, MutationError, make_mutator
from limen.safety.program import (Interface, Rejected, check_static, combine, exported,
                           reward_node_count)
from limen.safety.sandbox import Limits, Worker
from limen.evolution.store import RunStore
from limen.task import load_task, worker_env


@dataclass
class Settings:
    task: str = "gridworld-easy"
    mutator: str = "offline"
    iterations: int = 10
    seed: int = 0
    budget: dict = field(default_factory=dict)  # overrides of the task's Budget fields
    ppo: dict = field(default_factory=dict)  # overrides of PPOConfig fields
    seconds: float = 900.0  # per candidate, wall clock
    memory_mb: int = 8192  # per candidate, resident
    top_k: int = 3
    diverse_n: int = 2
    failures_n: int = 2
    evolve: str = "joint"  # joint | reward (φ fixed to the default) | obs (R fixed)
    iid: bool = False  # every mutation starts from the default with no feedback
    max_cost: float | None = None  # USD over the whole run, LLM mutators
    max_mutator_failures: int = 3  # consecutive failed mutations before stopping
    llm: dict = field(default_factory=dict)  # ClientSettings fields: model, base_url, ...
    prompts: str | None = None  # directory overriding limen/prompts/*.md
    prices: str | None = None  # price table overriding limen/mutators/prices.toml
    replay: str | None = None  # run directory whose replies the replay mutator uses
    workers: int = 1  # candidates evaluated at once (CPU workers)
    devices: list = field(default_factory=list)  # GPU ids: workers pinned to each
    workers_per_device: int | None = None  # workers sharing each GPU (None: the task's own)
    save_policies: bool = False  # keep each trained candidate's best policy in policies/<id>/
    fitness: str = "final"  # final (the paper's) | robust (min of final and 2x-budget success)


ROBUST_FACTOR = 2  # --fitness robust trains an archive entrant this many times as long


def evaluate_job(task: str, observation: str, reward: str, budget: dict, ppo: dict, seed: int,
                 progress=None, policy_dir: str | None = None, longer: dict | None = None) -> dict:
    """What the sandboxed worker runs for one candidate. ``longer`` (--fitness robust):
    ``factor``, the archive as plain data (``Evolution._longer``) and ``seconds``."""
    from limen.training.evaluate import evaluate_interface
    from limen.training.ppo import config_for

    t = load_task(task)
    cfg = config_for(t, **ppo)
    b = t.budget._replace(**budget)
    return evaluate_interface(t, Interface(observation, reward), b, cfg, seed=seed,
                              progress=progress, policy_dir=policy_dir,
                              go_on=longer and _go_on(b, cfg, **longer))


def _go_on(budget, cfg, factor: float, obs_edges: list, reward_edges: list, cells: list,
           seconds: float):
    """``evaluate_interface``'s ``go_on`` for a candidate that would enter the archive,
    where the learning rate is constant: the 2x training goes on from the 1x one, in the
    same job, with no second compile and no second 1x. None where it anneals."""
    from limen.training.ppo import plan, prefix_checkpoint

    c = prefix_checkpoint(budget, budget.longer(factor), cfg)
    if c is None:
        return None
    archive = Archive(obs_edges, reward_edges)
    archive.cells = {(i, j): {"fitness": f} for i, j, f in cells}
    return plan(budget.longer(factor), cfg.rollouts_per_update)[0] - c, archive.improves, seconds


def run_job(worker: Worker, kwargs: dict, limits: Limits | None = None,
            on_progress=None) -> dict:
    """``evaluate_job`` in the sandboxed ``worker``: its result, or a sandbox failure
    record. A job stopped while it went on to 2x keeps the 1x it told before
    (``progress(stage="trained")``), with a failed ``continued``."""
    trained = {}

    def heard(**m):
        if m.get("stage") == "trained":
            trained.update(m["result"])
        elif on_progress is not None:
            on_progress(**m)

    out = worker.run("limen.evolution.evolve:evaluate_job", kwargs, on_progress=heard, limits=limits)
    if not out.ok and trained:
        return {**trained, "continued": {"ok": False, "error": out.error}}
    result = out.value if out.ok else {
        "ok": False, "stage": "sandbox", "error": out.error, "trace": out.trace,
        "failure": out.kind, "timings": {"total_s": out.seconds}}
    if out.warmup_s is not None and isinstance(result.get("timings"), dict):
        result["timings"]["warmup_s"] = out.warmup_s  # a fresh worker's, not the candidate's
    return result


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def _cost(record: dict) -> float:
    return float(((record.get("meta") or {}).get("llm") or {}).get("cost_usd") or 0.0)


def make_settings_mutator(s: Settings):
    from limen.mutators.clients import ClientSettings

    return make_mutator(s.mutator, client=ClientSettings(**s.llm), prompts=s.prompts,
                        prices=s.prices, replay=s.replay)


def _elite(record: dict) -> bool:
    return bool(record.get("ok")) and record.get("obs_dim") is not None


def export_text(task, record: dict) -> str:
    task_name = task.name
    per_seed = ", ".join(f"{s:.3f}" for s in record.get("per_seed", []))
    header = (f"Interface discovered by LIMEN for task {task_name}\n"
              f"candidate {record['id']} (iteration {record['iteration']}), "
              f"success {record['fitness']:.3f} (per seed: {per_seed})\n"
              f"observation dimension {record['obs_dim']}, reward AST nodes "
              f"{record['reward_nodes']}\n"
              f"Score it again: limen eval --task {task_name} --interface THIS_FILE")
    return exported(Interface(record["observation"], record["reward"]), header, task.constants)


class Evolution:
    def __init__(self, settings: Settings, store: RunStore, mutator=None, on_event=None,
                 worker: Worker | None = None):
        self.s = settings
        self.store = store
        self.task = load_task(settings.task)
        if settings.evolve not in ("joint", "reward", "obs"):
            raise ValueError(f"unknown evolve mode {settings.evolve!r}: joint, reward or obs")
        if settings.fitness not in ("final", "robust"):
            raise ValueError(f"unknown fitness {settings.fitness!r}: final or robust")
        if why := self.task.budget._replace(**settings.budget).gate_error(self.task):
            raise ValueError(why)
        self.mutator = mutator or make_settings_mutator(settings)
        self.emit = on_event or (lambda kind, **data: None)
        self.streak = 0  # consecutive failed mutations in this process
        self.stopped: str | None = None  # why the run ended early
        self.worker = worker or self.new_worker()
        self.archive = Archive()
        self.records: list[dict] = []
        self.trained: dict[str, dict] = {}  # 1x results taken up from pending/ on resume

    def new_worker(self, env: dict | None = None) -> Worker:
        """A sandboxed worker with the run's limits and the task's environment (+ ``env``)."""
        return Worker(Limits(self.s.seconds, self.s.memory_mb), env=worker_env(self.task, env),
                      warmup=("limen.training.evaluate:warm_job", {"task": self.s.task}))

    def workers_per_device(self) -> int:
        """Workers per GPU: the run's setting, else the task's measured default, at most
        one per two CPU cores (each worker compiles its candidates on the CPU)."""
        if self.s.workers_per_device:
            return max(1, self.s.workers_per_device)
        cores = (os.cpu_count() or 2) // (2 * max(1, len(self.s.devices)))
        return max(1, min(getattr(self.task, "workers_per_device", 1), cores))

    # ---- state

    def restore(self) -> None:
        if self.store.exists():
            saved = self.store.settings()
            if saved.get("task") != self.s.task:
                raise ValueError(f"{self.store.root} holds a run of task {saved.get('task')!r}, "
                                 f"not {self.s.task!r}")
        else:
            self.store.create({**asdict(self.s), "created": _now()})
        self.records = self.store.load()
        for r in self.records:
            self.store.clear_pending(r["id"])  # left by a stop between the two writes
            if _elite(r):
                self.archive.add(r)

    def cost(self) -> float:
        return sum(_cost(r) for r in self.records)

    def best(self) -> dict | None:
        scored = [r for r in self.records if _elite(r)]
        return max(scored, key=lambda r: (r["fitness"], -r["iteration"])) if scored else None

    # ---- one candidate

    def prepare(self, record: dict) -> dict | None:
        """The source checks that are safe here, then the code file; a rejection result,
        or None when the candidate should be sent to a worker (here or a sim node)."""
        interface = Interface(record["observation"], record["reward"])
        try:
            check_static(interface)
        except Rejected as e:
            return {"ok": False, "stage": e.stage, "error": e.message, "failure": "rejected"}
        self.store.write_code(record["id"], combine(interface, f"candidate {record['id']}"))
        return None

    def _evaluate(self, record: dict, worker: Worker | None = None) -> dict:
        rejected = self.prepare(record)
        if rejected is not None:
            return rejected
        return self._run(record, worker)

    def _run(self, record: dict, worker: Worker | None = None) -> dict:
        """Train a prepared candidate in the worker (safe off the calling thread: no parsing,
        CPython's ast.parse is not thread-safe; its one write is its own pending/ file)."""
        self.emit("stage", id=record["id"], stage="queued")
        worker = worker or self.worker
        result = self.trained.pop(record["id"], None) or self._train(
            record, worker, self.s.budget,
            str(self.store.root / "policies" / record["id"]) if self.s.save_policies else None,
            self._longer() if self.s.fitness == "robust" else None)
        if self.s.fitness == "robust" and result.get("ok"):
            self._robust(record, result, worker)
        return result

    def _train(self, record: dict, worker: Worker, budget: dict, policy_dir=None,
               longer: dict | None = None) -> dict:
        return run_job(worker, {
            "task": self.s.task, "observation": record["observation"],
            "reward": record["reward"], "budget": budget, "ppo": self.s.ppo,
            "seed": self.s.seed, "policy_dir": policy_dir, "longer": longer},
            on_progress=lambda **m: self.emit("stage", id=record["id"], **m))

    def _longer(self) -> dict:
        """What the worker needs to decide alone whether a candidate would enter the
        archive, and so go on to 2x (``evaluate_job``): the archive's bins and fitnesses."""
        a = self.archive
        return {"factor": ROBUST_FACTOR, "obs_edges": list(a.obs_edges),
                "reward_edges": list(a.reward_edges),
                "cells": [[i, j, e["fitness"]] for (i, j), e in a.cells.items()],
                "seconds": 0.95 * self.s.seconds}

    def _robust(self, record: dict, result: dict, worker: Worker) -> None:
        """--fitness robust: the lower of the final success and the success of the same
        seeds trained at 2x the budget; that second run only for a full-budget candidate
        that would enter the archive (the others could not matter)."""
        twice = self._robust_start(record, result)
        if twice is not None:
            self.emit("stage", id=record["id"], stage="robust 2x")
            self._robust_end(result, annotate(self._train(record, worker, twice)))

    def _robust_start(self, record: dict, result: dict) -> dict | None:
        """Where the learning rate is constant the worker went on to 2x in the same job
        (``continued``): finish with it. Else, or if that stopped (out of time, or the job
        was stopped), the budget of a 2x training from the start, for an entrant; its 1x
        is kept in pending/ meanwhile. Run again on its own result, it returns the same."""
        result.update(fitness_final=result["fitness"], fitness_2x=None)
        went_on = result.pop("continued", None)
        if went_on is not None and not went_on["ok"]:
            result["notes"] = result.get("notes", []) + [
                f"the 2x training in the same job stopped ({went_on['error']}); "
                "it trains again from the start"]
            went_on = None
        if went_on is not None:
            result["timings"]["longer_s"] = went_on["timings"]["run_s"]
            self._robust_end(result, annotate({**went_on,
                                               "curves": result["curves"] + went_on["curves"]}))
        elif result.get("stage") == "full" and self.archive.improves(result):
            self.store.write_pending(record["id"], {"record": record, "trained": result})
            return self.task.budget._replace(**self.s.budget).longer(ROBUST_FACTOR)._asdict()
        return None

    def _robust_end(self, result: dict, second: dict) -> None:
        if not second.get("ok"):
            result["notes"] = result.get("notes", []) + [
                f"the 2x-budget run failed at {second.get('stage')}: {second.get('error')}"]
            result["fitness"] = 0.0  # an interface that cannot train longer is not robust
            return
        result.update(fitness_2x=second["fitness"], per_seed_2x=second["per_seed"],
                      steps_2x=second["steps_per_seed"], hacking_2x=second.get("hacking"),
                      curves_2x=second["curves"],
                      fitness=min(result["fitness_final"], second["fitness"]))

    def _finish(self, record: dict, result: dict) -> dict:
        record.update(result)
        annotate(record)
        if record.get("reward_nodes") is None:
            try:
                record["reward_nodes"] = reward_node_count(record["reward"])
            except SyntaxError:
                pass
        record["finished"] = _now()
        self.store.append(record)
        self.store.clear_pending(record["id"])
        self.records.append(record)
        status = self.archive.add(record) if _elite(record) else "failed"
        best = self.best()
        if best is record:
            self.store.write_best(export_text(self.task, record))
        self.emit("done", record=record, status=status, stats=self.archive.stats(), best=best)
        return record

    def default_record(self) -> dict:
        return {"id": "c0000", "iteration": 0, "parent": None, "mutator": "default",
                "note": "the task's default interface", "meta": {},
                "observation": self.task.default_observation, "reward": self.task.default_reward}

    def _context(self, iteration: int, rng: random.Random) -> MutationContext:
        if self.archive.cells:
            parent = self.archive.sample(rng)
        else:  # nothing trained yet (or everything failed): mutate the default
            parent = next((r for r in self.records if r["iteration"] == 0), self.default_record())
        top = self.archive.top(self.s.top_k)
        diverse = self.archive.diverse(rng, self.s.diverse_n, exclude=[e["id"] for e in top])
        failures = [r for r in self.records if not r.get("ok")][-self.s.failures_n:]
        if self.s.iid:  # the same prompt every time: the default, nothing learned
            parent = next((r for r in self.records if r["iteration"] == 0),
                          self.default_record())
            top, diverse, failures = [], [], []
        return MutationContext(self.task, parent, top, diverse, failures, rng, iteration,
                               self.s.evolve, self.s.iid)

    def _fix_mode(self, record: dict) -> None:
        """Reward-only runs keep the default φ, observation-only runs the default R."""
        if self.s.evolve == "reward":
            record["observation"] = self.task.default_observation
        elif self.s.evolve == "obs":
            record["reward"] = self.task.default_reward

    def _mutation_failed(self, record: dict, e: Exception) -> dict:
        """Record the failure (with any transcript) and decide whether the run stops."""
        meta = dict(getattr(e, "meta", {}) or {})
        transcript = meta.pop("transcript", None)
        if transcript is not None:
            self.store.write_transcript(record["id"], transcript)
        record.update(observation="", reward="", note="mutation failed", meta=meta)
        self.streak += 1
        if getattr(e, "fatal", False):
            self.stopped = f"stopped: {e}"
        elif self.streak >= self.s.max_mutator_failures:
            self.stopped = (f"stopped after {self.streak} failed mutations in a row; "
                            f"the last: {e}")
        trace = "" if isinstance(e, MutationError) else traceback.format_exc()[-3000:]
        return {"ok": False, "stage": "mutate", "failure": "mutator",
                "error": f"{type(e).__name__}: {e}", "trace": trace}

    def propose(self, iteration: int) -> tuple[dict, dict | None]:
        """The candidate of one iteration, and a failure result if mutation failed.
        ``step`` evaluates it here; a distributed driver evaluates it elsewhere."""
        cid = f"c{iteration:04d}"
        kept = self.store.pending(cid)
        if kept is not None:  # proposed (and maybe trained at 1x) before a stop
            if kept.get("trained"):
                self.trained[cid] = kept["trained"]
            self.emit("stage", id=cid, stage="taken up from pending/")
            return kept["record"], None
        if iteration == 0:
            return self.default_record(), None
        rng = random.Random(f"{self.s.seed}:{iteration}")
        ctx = self._context(iteration, rng)
        record = {"id": cid, "iteration": iteration, "parent": ctx.parent["id"],
                  "mutator": self.mutator.name}
        try:
            proposal = self.mutator.propose(ctx)
        except Exception as e:  # a failed mutation is a recorded failure, not a crash
            return record, self._mutation_failed(record, e)
        self.streak = 0
        meta = dict(proposal.meta)
        transcript = meta.pop("transcript", None)
        if transcript is not None:
            self.store.write_transcript(cid, transcript)
        record.update(observation=proposal.interface.observation,
                      reward=proposal.interface.reward, note=proposal.note, meta=meta)
        self._fix_mode(record)
        self.store.write_pending(cid, {"record": record})
        return record, None

    def should_stop(self) -> str | None:
        """Why no further candidate should be proposed (cost limit, failures), if so."""
        if not self.stopped and self.s.max_cost is not None and self.cost() >= self.s.max_cost:
            self.stopped = (f"stopped at the cost limit: ${self.cost():.4f} spent of "
                            f"--max-cost ${self.s.max_cost:.4f}")
        return self.stopped

    def step(self, iteration: int) -> dict:
        t0 = time.time()
        record, failed = self.propose(iteration)
        if failed is not None:
            return self._finish(record, failed)
        self.emit("start", id=record["id"], iteration=iteration, parent=record["parent"],
                  note=record["note"])
        result = self._evaluate(record)
        result["seconds"] = time.time() - t0
        return self._finish(record, result)

    def resume(self) -> list[int]:
        """Load what the run directory holds; the iterations still to evaluate."""
        self.restore()
        done = {r["iteration"] for r in self.records}
        self.emit("resume", done=len(done), total=self.s.iterations + 1,
                  torn=self.store.torn_lines, stats=self.archive.stats(), best=self.best(),
                  cost=self.cost())
        return [i for i in range(self.s.iterations + 1) if i not in done]

    def run(self) -> dict | None:
        if self.s.devices or self.s.workers > 1:
            from limen.evolution.parallel import run_parallel
            return run_parallel(self)
        todo = self.resume()
        try:
            for iteration in todo:
                stop.check()
                if self.should_stop():
                    self.emit("stop", reason=self.stopped, cost=self.cost())
                    break
                self.worker.start()  # a fresh one warms up while the mutator proposes
                self.step(iteration)
        finally:
            self.worker.close()
        return self.best()
