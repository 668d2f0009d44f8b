"""``limen evolve --batch G``: the offline mutator's genomes trained G at a time in one
graph, on a trainer compiled once per task (limen/genomes/).

The loop is asynchronous MAP-Elites as with K workers: whenever a slot of the batch is
free, a candidate is proposed from the archive as it stands. A genome goes to the batch
(one sandboxed worker that keeps it between jobs, one job per chunk: limen/genomes/
engine.py); anything else (the task's default, an LLM's program) to an ordinary worker
beside it, as ``limen evolve`` would evaluate it. The cascade is read per genome: one that
fails it leaves its slot to the next proposal while the others train on. Every finished
genome is told to the same :class:`Evolution` (its record, code file, archive), so resume
and stop rules are unchanged: a run killed mid-batch keeps each finished genome and
proposes the unfinished ones again from pending/.
"""

from __future__ import annotations

import time
import uuid
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from limen.core import stop
from limen.core.results import EvalResult
from limen.evolution.parallel import worker_envs
from limen.training.evaluate import passes_cascade


class Slot:
    """One genome in the batch: its candidate and its curve so far."""

    def __init__(self, candidate):
        self.candidate = candidate
        self.genome = candidate.record["meta"]["genome"]
        self.curves: list[dict] = []
        self.obs_dim = None
        self.run_s = 0.0
        self.compile_s = self.build_s = 0.0  # the batch's, for the genomes it started with

    @property
    def id(self) -> str:
        return self.candidate.record["id"]


def is_genome(candidate) -> bool:
    """Whether the batch can train it: a genome of the offline mutator's library."""
    return bool((candidate.record.get("meta") or {}).get("genome"))


def run_batched(evo, slots: int) -> dict | None:
    """Evaluate ``evo``'s candidates, genomes ``slots`` at a time in one batch; the best
    record."""
    s = evo.s
    if why := s.batch_refusal():
        raise ValueError(why)
    # On a GPU the batch and the ordinary worker share the card, each within its share.
    envs = worker_envs(s.devices[:1], 2, per_device=2) if s.devices else [{}, {}]
    batch_worker = evo.new_worker(envs[0])
    batch_worker.max_jobs = 1 << 30  # the batch lives in this worker: never recycled
    other = evo.new_worker(envs[1])
    batch_worker.start()
    evo.resume()
    token = uuid.uuid4().hex  # a new worker has no batch of this name: it builds one
    batch: list[Slot | None] = [None] * slots
    waiting = []  # candidates for the ordinary worker
    running = None  # (future, candidate) on it
    try:
        with ThreadPoolExecutor(1) as pool:
            while True:
                stop.check()
                while None in batch and not waiting and (candidate := evo.ask()) is not None:
                    if candidate.finished:
                        continue
                    if is_genome(candidate):
                        batch[batch.index(None)] = Slot(candidate)
                    else:
                        waiting.append(candidate)
                    if running is None and waiting:  # it trains while the batch does
                        candidate = waiting.pop(0)
                        running = (pool.submit(evo.evaluate, candidate, other), candidate)
                if running is None and waiting:
                    candidate = waiting.pop(0)
                    running = (pool.submit(evo.evaluate, candidate, other), candidate)
                if any(batch):
                    _chunk(evo, batch_worker, batch, token, waiting)
                elif running is not None:
                    running[0].result()
                if running is not None and running[0].done():
                    future, candidate = running
                    evo.tell(candidate, future.result(), worker="ordinary")
                    running = None
                if not any(batch) and running is None and not waiting and not evo.asking():
                    break
    finally:
        batch_worker.close()
        other.close()
        evo.worker.close()
    return evo.best()


def _chunk(evo, worker, batch: list, token: str, waiting: list) -> None:
    """One batch job: each slot's genome trains one chunk; finished genomes are told, and
    one too wide for the library trainer joins ``waiting`` (the ordinary worker's)."""
    s = evo.s
    for slot in batch:
        if slot is not None and not slot.curves:
            evo.emit("stage", id=slot.id, stage="batched")
    job = {"task": s.task, "budget": s.budget, "ppo": s.ppo, "seed": s.seed, "token": token,
           "slots": [None if x is None else {"id": x.id, "genome": x.genome} for x in batch],
           **evo.mode_args()}
    out = worker.run("limen.genomes.engine:batch_job", job)
    if not out.ok:  # the batch is gone with its worker: every genome in it is a failure
        for i, slot in enumerate(batch):
            if slot is not None:
                _tell(evo, slot, EvalResult.failed("sandbox", out.error, out.kind,
                                                   trace=out.trace))
                batch[i] = None
        return
    r = out.value
    if r["fresh"]:
        for slot in batch:
            if slot is not None and slot.curves:  # a new worker: it starts again
                slot.curves, slot.run_s = [], 0.0
        evo.emit("batch", compile_s=r["compile_s"], build_s=r["build_s"])
    live = sum(m is not None for m in r["metrics"])
    for i, slot in enumerate(batch):
        if slot is None:
            continue
        if str(i) in r["started"]:
            started = r["started"][str(i)]
            if started.get("wide"):  # wider than the library trainer: trained as a program
                evo.emit("stage", id=slot.id, stage=f"φ of {started['obs_dim']} values: "
                                                    "trained the ordinary way")
                waiting.append(slot.candidate)
                batch[i] = None
                continue
            if not started["ok"]:
                _tell(evo, slot, EvalResult.from_json(started))
                batch[i] = None
                continue
            slot.obs_dim = started["obs_dim"]
            slot.compile_s, slot.build_s = r["compile_s"], r["build_s"]  # build holds compile
        m = r["metrics"][i]
        if m is None:
            continue
        m["steps"] = (len(slot.curves) + 1) * r["steps_per_chunk"]
        slot.curves.append(m)
        slot.run_s += r["chunk_s"] / max(live, 1)  # its share of the batch's chunk
        done = len(slot.curves)
        evo.emit("stage", id=slot.id, stage="batched", chunk=done, chunks=r["chunks"])
        result = _verdict(evo, slot, done, r, len(batch))
        if result is not None:
            _tell(evo, slot, result)
            batch[i] = None


def _verdict(evo, slot: Slot, done: int, r: dict, size: int) -> EvalResult | None:
    """The genome's result once the cascade stopped it or the full budget is done."""
    budget = evo.s.budget_on(evo.task)
    m = slot.curves[-1]
    per_seed = [float(x) for x in m["eval_success"]]
    failed_gate = (done == r["cascade_chunks"] < r["chunks"]
                   and not passes_cascade(m, budget))
    if not failed_gate and done < r["chunks"]:
        return None
    notes = [f"trained as data in a batch of {size} genomes on the task's library trainer "
             "(limen/genomes/); `limen eval` re-trains its code file the ordinary way"]
    return EvalResult(ok=True, stage="cascade" if failed_gate else "full",
                      obs_dim=slot.obs_dim, fitness=float(np.mean(per_seed)),
                      per_seed=per_seed, curves=slot.curves, notes=notes,
                      passed_cascade=not failed_gate, steps_per_seed=m["steps"],
                      batched={"slots": size},
                      timings={"build_s": slot.build_s, "compile_s": slot.compile_s,
                               "run_s": slot.run_s})


def _tell(evo, slot: Slot, result: EvalResult) -> None:
    result.time("total_s", time.time() - slot.candidate.started)
    evo.tell(slot.candidate, result, worker="batch")
