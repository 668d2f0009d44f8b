"""The outer loop: sample a parent, mutate, check, evaluate in the sandbox, insert.

Iteration 0 evaluates the task's default interface, so every run is measured
against it. Each iteration's randomness comes from ``(seed, iteration)`` and the
archive is rebuilt from the stored candidates, so a resumed run continues where
the killed one stopped and never evaluates a finished candidate again.
"""

from __future__ import annotations

import datetime as dt
import random
import time
import traceback
from dataclasses import asdict, dataclass, field

from limen.archive import Archive
from limen.mutators import MutationContext, make_mutator
from limen.program import (Interface, Rejected, check_static, combine, constants_preamble,
                           reward_node_count)
from limen.sandbox import Limits, Worker
from limen.store import RunStore
from limen.task import load_task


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
    save_policies: bool = False  # keep each trained candidate's best policy in policies/<id>/


def evaluate_job(task: str, observation: str, reward: str, budget: dict, ppo: dict, seed: int,
                 progress=None, policy_dir: str | None = None) -> dict:
    """What the sandboxed worker runs for one candidate."""
    from limen.evaluate import evaluate_interface
    from limen.ppo import config_for

    t = load_task(task)
    cfg = config_for(t, **ppo)
    return evaluate_interface(t, Interface(observation, reward), t.budget._replace(**budget),
                              cfg, seed=seed, progress=progress, policy_dir=policy_dir)


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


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
    text = combine(Interface(record["observation"], record["reward"]), header)
    preamble = constants_preamble(text, task.constants)
    if preamble:  # after the header comment, before the programs
        cut = text.index("\n\n") + 2
        text = text[:cut] + preamble + text[cut:]
    return text


class Evolution:
    def __init__(self, settings: Settings, store: RunStore, mutator=None, on_event=None,
                 worker: Worker | None = None):
        self.s = settings
        self.store = store
        self.task = load_task(settings.task)
        self.mutator = mutator or make_mutator(settings.mutator)
        self.emit = on_event or (lambda kind, **data: None)
        self.worker = worker or Worker(Limits(settings.seconds, settings.memory_mb))
        self.archive = Archive()
        self.records: list[dict] = []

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
            if _elite(r):
                self.archive.add(r)

    def best(self) -> dict | None:
        scored = [r for r in self.records if _elite(r)]
        return max(scored, key=lambda r: (r["fitness"], -r["iteration"])) if scored else None

    # ---- one candidate

    def _evaluate(self, record: dict) -> dict:
        interface = Interface(record["observation"], record["reward"])
        try:
            check_static(interface)
        except Rejected as e:
            return {"ok": False, "stage": e.stage, "error": e.message, "failure": "rejected"}
        self.store.write_code(record["id"], combine(interface, f"candidate {record['id']}"))
        self.emit("stage", id=record["id"], stage="queued")
        out = self.worker.run(
            "limen.evolve:evaluate_job",
            {"task": self.s.task, "observation": record["observation"],
             "reward": record["reward"], "budget": self.s.budget, "ppo": self.s.ppo,
             "seed": self.s.seed,
             "policy_dir": (str(self.store.root / "policies" / record["id"])
                            if self.s.save_policies else None)},
            on_progress=lambda **m: self.emit("stage", id=record["id"], **m))
        if out.ok:
            return out.value
        return {"ok": False, "stage": "sandbox", "error": out.error, "trace": out.trace,
                "failure": out.kind, "timings": {"total_s": out.seconds}}

    def _finish(self, record: dict, result: dict) -> dict:
        record.update(result)
        if record.get("reward_nodes") is None:
            try:
                record["reward_nodes"] = reward_node_count(record["reward"])
            except SyntaxError:
                pass
        record["finished"] = _now()
        self.store.append(record)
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
        return MutationContext(self.task, parent, top, diverse, failures, rng, iteration)

    def step(self, iteration: int) -> dict:
        cid = f"c{iteration:04d}"
        t0 = time.time()
        if iteration == 0:
            record = self.default_record()
        else:
            rng = random.Random(f"{self.s.seed}:{iteration}")
            ctx = self._context(iteration, rng)
            record = {"id": cid, "iteration": iteration, "parent": ctx.parent["id"],
                      "mutator": self.mutator.name}
            try:
                proposal = self.mutator.propose(ctx)
            except Exception as e:  # a failed mutation is a recorded failure, not a crash
                record.update(observation="", reward="", note="mutation failed", meta={})
                return self._finish(record, {
                    "ok": False, "stage": "mutate", "failure": "mutator",
                    "error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc()[-3000:]})
            record.update(observation=proposal.interface.observation,
                          reward=proposal.interface.reward, note=proposal.note,
                          meta=proposal.meta)
        self.emit("start", id=cid, iteration=iteration, parent=record["parent"],
                  note=record["note"])
        result = self._evaluate(record)
        result["seconds"] = time.time() - t0
        return self._finish(record, result)

    def run(self) -> dict | None:
        self.restore()
        done = {r["iteration"] for r in self.records}
        self.emit("resume", done=len(done), total=self.s.iterations + 1,
                  torn=self.store.torn_lines, stats=self.archive.stats(), best=self.best())
        try:
            for iteration in range(self.s.iterations + 1):
                if iteration not in done:
                    self.step(iteration)
        finally:
            self.worker.close()
        return self.best()
