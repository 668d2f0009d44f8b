"""The outer loop: sample a parent, mutate, check, evaluate in the sandbox, insert.

Iteration 0 evaluates the task's default interface, so every run is measured
against it. Each iteration's randomness comes from ``(seed, iteration)`` and the
archive is rebuilt from the stored candidates, so a resumed run continues where
the killed one stopped and never evaluates a finished candidate again.

:class:`Evolution` is driven through ``ask``/``tell``: ``ask`` gives the next candidate
with the job that evaluates it (the keyword arguments of :func:`evaluate_job`), the
scheduler runs the job wherever it likes (here, a pool of local workers, a ``sim`` node)
and ``tell`` takes the result back. Its own ``run`` is the sequential scheduler;
``limen.evolution.parallel`` and ``limen.evolution.distributed`` are the others.
"""

from __future__ import annotations

import datetime as dt
import os
import random
import time
import traceback
from dataclasses import asdict, dataclass, replace

from limen.core import stop
from limen.core.archive import Archive
from limen.core.record import best_elite, is_elite, total_cost
from limen.core.results import EvalResult
from limen.core.settings import ROBUST_FACTOR, Settings
from limen.core.store import RunStore
from limen.core.task import load_task, worker_env
from limen.jobs.evaluate import EvalJob, run_job
from limen.mutators import MutationContext, MutationError, make_mutator
from limen.safety.program import Interface, Rejected, check_static, combine, exported, \
    reward_node_count
from limen.safety.sandbox import Limits, Worker
from limen.training.hacking import annotate


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def make_settings_mutator(s: Settings):
    from limen.mutators.clients import ClientSettings

    return make_mutator(s.mutator, client=ClientSettings(**s.llm), prompts=s.prompts,
                        prices=s.prices, replay=s.replay)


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


@dataclass
class Candidate:
    """A candidate between ``Evolution.ask`` and the ``tell`` that finishes it.

    A scheduler runs ``job`` (the keyword arguments of :func:`evaluate_job`; :func:`run_job`
    runs them in a sandboxed worker) and hands the result to ``Evolution.tell``. That
    stores the record, or (--fitness robust, an archive entrant) gives the candidate back
    with a follow-up job: its 2x-budget training. ``job`` is None once it is finished.
    """

    record: dict  # its candidates.jsonl line so far: id, iteration, parent, φ and R, note
    job: EvalJob | None  # what to run next; None: finished, ``record`` is stored
    started: float  # time.time() when it was asked for: the record's "seconds" count here
    first: EvalResult | None = None  # --fitness robust: the 1x result, while ``job`` is the 2x

    @property
    def finished(self) -> bool:
        return self.job is None

    @property
    def is_2x(self) -> bool:
        """Whether ``job`` is the 2x-budget training of a --fitness robust entrant."""
        return self.first is not None

    @property
    def job_id(self) -> str:
        """A name for ``job``, unique in the run: the candidate's id, with ``-2x`` for
        its 2x training."""
        return f"{self.record['id']}-2x" if self.is_2x else self.record["id"]


class Evolution:
    """One run: its settings, run directory, archive and mutator.

    A scheduler drives it so: ``resume()`` once; then, while ``ask()`` gives candidates,
    run each one's ``job`` and ``tell`` the result, until ``tell`` returns it finished
    (a --fitness robust entrant has a second job). Jobs may be out several at once and
    come back in any order. ``ask``, ``tell`` and ``finish`` belong on one thread (they
    parse programs and write the run directory); ``evaluate`` may run on others.
    """

    def __init__(self, settings: Settings, store: RunStore, mutator=None, on_event=None,
                 worker: Worker | None = None):
        self.s = settings
        self.store = store
        self.task = load_task(settings.task, settings.observe)
        settings.validate(self.task)
        self.mutator = mutator or make_settings_mutator(settings)
        self.emit = on_event or (lambda kind, **data: None)
        self.streak = 0  # consecutive failed mutations in this process
        self.stopped: str | None = None  # why the run ended early
        self.worker = worker or self.new_worker()
        self.archive = Archive()
        self.records: list[dict] = []
        self.todo: list[int] = []  # iterations ``ask`` has still to give (``resume``)
        self._kept_1x: dict[str, EvalResult] = {}  # 1x results taken up from pending/ on resume
        self._seeds: tuple[str, list] | None = None  # --seed-from: its mode, best records
        if settings.seed_from and not store.exists():
            self.seeds()  # a bad --seed-from fails here, before anything runs

    def new_worker(self, env: dict | None = None) -> Worker:
        """A sandboxed worker with the run's limits and the task's environment (+ ``env``)."""
        # LIMEN_TRACER_SPARE: the next candidate's tracing process starts while this one
        # trains (limen/safety/graphs.py), the first one with the warm-up.
        env = {"LIMEN_TRACER_SPARE": "1", **(env or {})}
        return Worker(Limits(self.s.seconds, self.s.memory_mb), env=worker_env(self.task, env),
                      warmup=("limen.training.evaluate:warm_job",
                              {"task": self.s.task, **self.mode_args()}))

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
            if saved.get("observe", "sim") != self.s.observe:
                raise ValueError(f"{self.store.root} holds a run in observe mode "
                                 f"{saved.get('observe', 'sim')!r}, not {self.s.observe!r}")
        else:
            self.store.create({**asdict(self.s), "created": _now()})
        self.records = self.store.load()
        for r in self.records:
            self.store.clear_pending(r["id"])  # left by a stop between the two writes
            if is_elite(r):
                self.archive.add(r)

    def resume(self) -> list[int]:
        """Load what the run directory holds; the iterations still to evaluate (those
        ``ask`` gives, in order)."""
        self.restore()
        done = {r["iteration"] for r in self.records}
        self.emit("resume", done=len(done), total=self.s.iterations + 1,
                  torn=self.store.torn_lines, stats=self.archive.stats(), best=self.best(),
                  cost=self.cost())
        self.todo = [i for i in range(self.s.iterations + 1) if i not in done]
        return list(self.todo)

    def cost(self) -> float:
        return total_cost(self.records)

    def best(self) -> dict | None:
        return best_elite(self.records)

    # ---- ask/tell: what a scheduler drives

    def asking(self) -> bool:
        """Whether ``ask`` has a candidate to give: iterations are left and no stop rule
        holds. The first time one does (cost limit, failed mutations), a "stop" event
        says why and the iterations left are dropped."""
        if self.todo and self.should_stop():
            self.emit("stop", reason=self.stopped, cost=self.cost())
            self.todo = []
        return bool(self.todo)

    def ask(self, iteration: int | None = None) -> Candidate | None:
        """The next iteration's candidate, with the job that evaluates it; None once
        ``asking`` is over. ``iteration`` names one instead (``step``; no stop rule).

        It may come back finished, its record stored (a failed mutation, a program the
        static checks reject), or with its 2x job (--fitness robust, resumed: its 1x was
        kept in pending/); a scheduler just looks at ``job``."""
        if iteration is None:
            if not self.asking():
                return None
            iteration = self.todo.pop(0)
        elif iteration in self.todo:
            self.todo.remove(iteration)
        started = time.time()
        record, failed = self.propose(iteration)
        if failed is None:
            self.emit("start", id=record["id"], iteration=iteration, parent=record["parent"],
                      note=record["note"])
            failed = self.prepare(record)  # parsing stays on this thread
        if failed is not None:  # told in place of a job's result: stored as it is
            return self.tell(Candidate(record, None, started), failed)
        candidate = Candidate(record, self.job(record), started)
        kept = self._kept_1x.pop(record["id"], None)
        return candidate if kept is None else self.tell(candidate, kept)

    def job(self, record: dict) -> EvalJob:
        """The job that evaluates ``record`` at the run's budget: the one ``ask`` gives.
        For --fitness robust, ``longer`` holds the archive as it stands, by which the
        worker decides alone whether to go on to 2x."""
        policies = self.store.root / "policies" / record["id"]
        return replace(self._job_at(record, self.s.budget),
                       policy_dir=str(policies) if self.s.save_policies else None,
                       checkpoint_dir=str(self.store.checkpoint_dir(record["id"])),
                       longer=self._longer() if self.s.fitness == "robust" else None)

    def _job_at(self, record: dict, budget: dict) -> EvalJob:
        return EvalJob(self.s.task, record["observation"], record["reward"], budget,
                       self.s.ppo, self.s.seed, self.s.observe)

    def mode_args(self) -> dict:
        """The observe mode as a job argument: none in sim mode, as jobs were before it."""
        return {} if self.s.observe == "sim" else {"observe": self.s.observe}

    def evaluate(self, candidate: Candidate, worker: Worker | None = None) -> EvalResult:
        """Run ``candidate.job`` in a sandboxed worker of this process (``worker``, else
        the run's own) and return the result for ``tell``; its progress comes as "stage"
        events. Safe off the calling thread: it neither parses (CPython's ast.parse is not
        thread-safe) nor writes."""
        cid = candidate.record["id"]
        self.emit("stage", id=cid, stage="robust 2x" if candidate.is_2x else "queued")
        return run_job(worker or self.worker, candidate.job,
                       on_progress=lambda **m: self.emit("stage", id=cid, **m))

    def tell(self, candidate: Candidate, result: EvalResult, **about) -> Candidate:
        """Take the result of ``candidate.job`` (``run_job``'s, wherever it ran) and
        return the candidate: finished, its record stored (candidates.jsonl, archive,
        best_interface.py, a "done" event), or with a next job to run and tell (--fitness
        robust: an archive entrant's 2x training; its 1x waits in pending/ meanwhile).
        ``about`` are fields the scheduler adds to the record, such as who evaluated it."""
        if candidate.is_2x:
            outcome = candidate.first
            self._robust_end(outcome, annotate(result))
        else:
            outcome = result
        candidate.record.update(seconds=time.time() - candidate.started, **about)
        if not candidate.is_2x and self.s.fitness == "robust" and outcome.ok:
            twice = self._robust_start(candidate.record, outcome)
            if twice is not None:
                candidate.first, candidate.job = outcome, self._job_at(candidate.record, twice)
                return candidate
        self.finish(candidate.record, outcome)
        candidate.job = None
        return candidate

    def finish(self, record: dict, result: EvalResult | None) -> dict:
        """Store ``record`` with ``result`` merged in: candidates.jsonl, the archive,
        best_interface.py if it is the best, a "done" event. ``tell`` ends here; call it
        only for a record whose result is final already (``limen ablate`` copies a trained
        default into another run: ``result`` None, the record holds it)."""
        if result is not None:
            record.update(result.to_json())
        if self.s.observe != "sim":
            record["observe"] = self.s.observe  # which mode evolved it: a sim φ is not deployable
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
        status = self.archive.add(record) if is_elite(record) else "failed"
        best = self.best()
        if best is record:
            self.store.write_best(export_text(self.task, record))
        self.emit("done", record=record, status=status, stats=self.archive.stats(), best=best)
        return record

    # ---- the sequential scheduler

    def step(self, iteration: int) -> dict:
        """Evaluate ``iteration`` here, from its proposal to its stored record."""
        candidate = self.ask(iteration)
        while not candidate.finished:
            candidate = self.tell(candidate, self.evaluate(candidate))
        return candidate.record

    def run(self) -> dict | None:
        if self.s.batch:
            from limen.evolution.batched import run_batched
            return run_batched(self, self.s.batch)
        if self.s.devices or self.s.workers > 1:
            from limen.evolution.parallel import run_parallel
            return run_parallel(self)
        self.resume()
        try:
            while True:
                stop.check()
                if not self.asking():
                    break
                self.worker.start()  # a fresh one warms up while the mutator proposes
                self.step(self.todo[0])
        finally:
            self.worker.close()
        return self.best()

    # ---- one candidate

    def prepare(self, record: dict) -> EvalResult | None:
        """The source checks that are safe here, then the code file; a rejection result,
        or None when the candidate should be sent to a worker (here or a sim node)."""
        interface = Interface(record["observation"], record["reward"])
        try:
            check_static(interface)
        except Rejected as e:
            return EvalResult.failed(e.stage, e.message, "rejected")
        self.store.write_code(record["id"], combine(interface, f"candidate {record['id']}"))
        return None

    def _longer(self) -> dict:
        """What the worker needs to decide alone whether a candidate would enter the
        archive, and so go on to 2x (``evaluate_job``): the archive's bins and fitnesses."""
        a = self.archive
        return {"factor": ROBUST_FACTOR, "obs_edges": list(a.obs_edges),
                "reward_edges": list(a.reward_edges),
                "cells": [[i, j, e["fitness"]] for (i, j), e in a.cells.items()],
                "seconds": 0.95 * self.s.seconds}

    def _robust_start(self, record: dict, result: EvalResult) -> dict | None:
        """--fitness robust, a 1x result in: the lower of the final success and the
        success of the same seeds trained at 2x the budget; that second run only for a
        full-budget candidate that would enter the archive (the others could not matter).
        Where the learning rate is constant the worker went on to 2x in the same job
        (``continued``): finish with it. Else, or if that stopped (out of time, or the job
        was stopped), the budget of a 2x training from the start, for an entrant; its 1x
        is kept in pending/ meanwhile. Run again on its own result, it returns the same."""
        result.fitness_final, result.fitness_2x = result.fitness, None
        went_on, result.continued = result.continued, None
        if went_on is not None and not went_on["ok"]:
            result.note(f"the 2x training in the same job stopped ({went_on['error']}); "
                        "it trains again from the start")
            went_on = None
        if went_on is not None:
            result.time("longer_s", went_on["timings"]["run_s"])
            second = EvalResult.from_json(went_on)
            second.curves = result.curves + second.curves
            self._robust_end(result, annotate(second))
        elif result.stage == "full" and self.archive.improves(result.to_json()):
            self.store.write_pending(record["id"], {"record": record,
                                                    "trained": result.to_json()})
            return self.s.budget_on(self.task).longer(ROBUST_FACTOR)._asdict()
        return None

    def _robust_end(self, result: EvalResult, second: EvalResult) -> None:
        if not second.ok:
            result.note(f"the 2x-budget run failed at {second.stage}: {second.error}")
            result.fitness = 0.0  # an interface that cannot train longer is not robust
            return
        result.fitness_2x, result.per_seed_2x = second.fitness, second.per_seed
        result.steps_2x, result.hacking_2x = second.steps_per_seed, second.hacking
        result.curves_2x = second.curves
        result.fitness = min(result.fitness_final, second.fitness)

    def default_record(self) -> dict:
        return {"id": "c0000", "iteration": 0, "parent": None, "mutator": "default",
                "note": "the task's default interface", "meta": {},
                "observation": self.task.default_observation, "reward": self.task.default_reward}

    def context(self, iteration: int) -> MutationContext:
        """What the mutator sees at ``iteration``: a parent, elites, recent failures, and
        the iteration's own random stream (the same on every resume)."""
        rng = random.Random(f"{self.s.seed}:{iteration}")
        default = next((r for r in self.records if r["iteration"] == 0), None)
        # Parallel workers: while the default still trains, elites that all scored 0 are
        # no better parents than it (go1-push robot mode, 2026-12-22: c0003 came from c0002).
        if self.archive.cells and (self.archive.best_fitness() > 0 or default is not None):
            parent = self.archive.sample(rng)
        else:  # nothing trained yet (or everything failed): mutate the default
            parent = default or self.default_record()
        top = self.archive.top(self.s.top_k)
        diverse = self.archive.diverse(rng, self.s.diverse_n, exclude=[e["id"] for e in top])
        failures = [r for r in self.records if not r.get("ok")][-self.s.failures_n:]
        if self.s.iid:  # the same prompt every time: the default, nothing learned
            parent = default or self.default_record()
            top, diverse, failures = [], [], []
        return MutationContext(self.task, parent, top, diverse, failures, rng, iteration,
                               self.s.evolve, self.s.iid)

    def _fix_mode(self, record: dict) -> None:
        """Reward-only runs keep the default φ, observation-only runs the default R."""
        if self.s.evolve == "reward":
            record["observation"] = self.task.default_observation
        elif self.s.evolve == "obs":
            record["reward"] = self.task.default_reward

    def _mutation_failed(self, record: dict, e: Exception) -> EvalResult:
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
        return EvalResult.failed("mutate", f"{type(e).__name__}: {e}", "mutator", trace=trace)

    def propose(self, iteration: int) -> tuple[dict, EvalResult | None]:
        """The candidate of one iteration, and a failure result if mutation failed
        (``ask`` goes on from here)."""
        cid = f"c{iteration:04d}"
        kept = self.store.pending(cid)
        if kept is not None:  # proposed (and maybe trained at 1x) before a stop
            if kept.get("trained"):
                self._kept_1x[cid] = EvalResult.from_json(kept["trained"])
            self.emit("stage", id=cid, stage="taken up from pending/")
            return kept["record"], None
        if iteration == 0:
            return self.default_record(), None
        # seed_n first: past it the source run is not read (it may be gone by then)
        if (self.s.seed_from and iteration <= self.s.seed_n
                and iteration <= len(self.seeds()[1])):
            return self._seeded(cid, iteration)
        ctx = self.context(iteration)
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

    def seeds(self) -> tuple[str, list]:
        """--seed-from's run: its observe mode and best records (read once, when first
        needed, so a resumed run past its seeds no longer needs that run)."""
        if self._seeds is None:
            from limen.mutators.port import source_elites
            self._seeds = source_elites(self.s.seed_from, self.task.name, self.s.seed_n)
        return self._seeds

    def _seeded(self, cid: str, iteration: int) -> tuple[dict, EvalResult | None]:
        """Iteration ``iteration`` of a --seed-from run: that run's ``iteration``-th best
        candidate, carried into this run's observe mode (limen/mutators/port.py)."""
        from limen.mutators.port import port

        observe, elites = self.seeds()
        record = {"id": cid, "iteration": iteration, "parent": None, "mutator": "port"}
        try:
            proposal = port(self.task, elites[iteration - 1], self.s.seed_from, observe)
        except MutationError as e:
            return record, self._mutation_failed(record, e)
        record.update(observation=proposal.interface.observation,
                      reward=proposal.interface.reward, note=proposal.note,
                      meta=dict(proposal.meta))
        self._fix_mode(record)
        self.store.write_pending(cid, {"record": record})
        return record, None

    def should_stop(self) -> str | None:
        """Why no further candidate should be proposed (cost limit, failures), if so."""
        if not self.stopped and self.s.max_cost is not None and self.cost() >= self.s.max_cost:
            self.stopped = (f"stopped at the cost limit: ${self.cost():.4f} spent of "
                            f"--max-cost ${self.s.max_cost:.4f}")
        return self.stopped
