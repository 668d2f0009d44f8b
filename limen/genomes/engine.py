"""The worker's side of batched evaluation: G slots of genomes × S seeds on one compiled
genome trainer, kept in the worker process from one job to the next.

The scheduler (limen/evolution/batched.py) sends one :func:`batch_job` per chunk: the
genome each slot holds (or None). A slot whose genome changed starts fresh (its runners
initialised, a genome with a non-finite gene rejected); then every slot trains one chunk
and is evaluated, in one graph. Slots are independent: a genome stopped at the cascade
leaves its slot to the next one while the others go on. A new worker (the old one
crashed or was stopped) has no batch: it builds one and the scheduler hears ``fresh``,
so slots in progress start again rather than pretend to go on.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from limen.genomes.library import Library, load_library, nonfinite_genes, sample_outputs
from limen.training.rollout import tree_where

_BATCHES: dict[str, "Batch"] = {}  # token -> the batch this worker holds for that run


class Batch:
    """One run's slots on one compiled trainer (built inside the worker)."""

    def __init__(self, task, budget, cfg, seed: int, slots: int):
        from limen.training.evaluate import _transitions, privileged_program
        from limen.training.trainer import compile_trainer, make_trainer

        t0 = time.perf_counter()
        transitions = _transitions(task)
        self.library: Library = load_library(task, transitions)
        self.samples = sample_outputs(self.library, transitions)
        self.slots, self.seeds = slots, budget.seeds
        phi, privileged_dim = self.library.phi, 0
        if (privileged := privileged_program(task, transitions)) is not None:
            phi, privileged_dim = _with_privileged(self.library, privileged)
        self.trainer = make_trainer(task, phi, self.library.reward, self.library.width,
                                    budget, cfg, privileged_dim, genes=True)
        keys = jax.random.split(jax.random.key(seed), budget.seeds)  # every genome's seeds
        self.keys = jnp.concatenate([keys] * slots)
        first = self.library.family.default_genome(self.library.hints)
        genes = self.library.stack([first] + [None] * (slots - 1), self.seeds)
        self.init, self.advance, self.runner, self.compile_s = compile_trainer(
            self.trainer, (self.keys, genes))
        self.replace = jax.jit(_replace, donate_argnums=0)
        self.ids: list[str | None] = [None] * slots
        self.build_s = time.perf_counter() - t0

    def assign(self, slots: list[dict | None]) -> dict[int, dict]:
        """Give each slot its genome (``{"id", "genome"}`` or None); a slot whose id changed
        starts fresh. Returns, per slot started, ``obs_dim`` or the rejection."""
        started, genomes = {}, []
        for i, slot in enumerate(slots):
            if slot is not None and slot["id"] != self.ids[i]:
                started[i] = self._check(slot["genome"])
                slot = slot if started[i]["ok"] else None  # rejected: the slot stays empty
            genomes.append(None if slot is None else slot["genome"])
        ids = [None if g is None else slots[i]["id"] for i, g in enumerate(genomes)]
        fresh = [i in started and g is not None for i, g in enumerate(genomes)]
        if any(fresh) or ids != self.ids:
            if all(g is None for g in genomes):
                genomes = [self.library.family.default_genome(self.library.hints)] + genomes[1:]
            genes = self.library.stack(genomes, self.seeds)
            active = np.repeat([cid is not None for cid in ids], self.seeds)
            self.runner = self.replace(self.runner, self.init((self.keys, genes)),
                                       np.repeat(fresh, self.seeds), active)
        self.ids = ids
        return started

    def _check(self, genome: dict) -> dict:
        if self.library.obs_dim(genome) > self.library.width:  # the scheduler sends it on
            return {"ok": False, "wide": True, "obs_dim": self.library.obs_dim(genome)}
        try:
            genes = self.library.genes(genome)
        except ValueError as e:
            return {"ok": False, "stage": "load", "error": str(e), "failure": "rejected"}
        bad = nonfinite_genes(self.library, genome, *self.samples)
        if bad:
            return {"ok": False, "stage": "finite", "failure": "rejected",
                    "error": f"the genes {bad} gave NaN or inf on real states"}
        if not 1 <= int(genes.obs_dim):
            return {"ok": False, "stage": "shape", "failure": "rejected",
                    "error": "the genome's φ has no features"}
        return {"ok": True, "obs_dim": int(genes.obs_dim)}

    def chunk(self) -> list[dict | None]:
        """One chunk of training and the evaluation for every slot: each filled slot's
        metrics (lists over its seeds), None for an empty one."""
        self.runner, m = self.advance(self.runner)
        m = {k: np.asarray(v) for k, v in m.items()}
        out = []
        for i, cid in enumerate(self.ids):
            rows = slice(i * self.seeds, (i + 1) * self.seeds)
            out.append(None if cid is None else {k: v[rows].tolist() for k, v in m.items()})
        return out


def _replace(runner, fresh, rows, active):
    """``fresh`` runners where ``rows``, the old ones elsewhere; ``active`` flags on all."""
    runner = tree_where(rows, fresh, runner)
    return runner._replace(genes=runner.genes._replace(active=active))


def _with_privileged(library: Library, privileged):
    """Robot mode: the genome's φ on the sensors, then the sim default φ for the critic."""
    def phi(state, genes):
        return jnp.concatenate([library.phi(state, genes),
                                privileged.get_observation(state)])
    return phi, privileged.obs_dim


def batch_job(task: str, budget: dict, ppo: dict, seed: int, slots: list, token: str,
              observe: str = "sim", progress=None) -> dict:
    """What the sandboxed worker runs for a batch, once per chunk: assign ``slots``, train
    and evaluate one chunk. Returns ``fresh`` (this worker built the batch now),
    ``started`` (slot -> ``obs_dim`` or its rejection), ``metrics`` (per slot), the
    trainer's plan and timings."""
    from limen.core.task import load_task
    from limen.training import cpu_linalg
    from limen.training.config import config_for

    cpu_linalg.install()
    fresh = token not in _BATCHES
    if fresh:
        _BATCHES.clear()  # one run's batch per worker
        t = load_task(task, observe)
        _BATCHES[token] = Batch(t, t.budget._replace(**budget), config_for(t, **ppo), seed,
                                len(slots))
    batch = _BATCHES[token]
    started = batch.assign(slots)
    t0 = time.perf_counter()
    metrics = batch.chunk() if any(i is not None for i in batch.ids) else [None] * len(slots)
    tr = batch.trainer
    return {"fresh": fresh, "started": {str(k): v for k, v in started.items()},
            "metrics": metrics, "chunks": tr.chunks, "cascade_chunks": tr.cascade_chunks,
            "steps_per_chunk": tr.steps_per_chunk, "chunk_s": time.perf_counter() - t0,
            "compile_s": batch.compile_s if fresh else 0.0,
            "build_s": batch.build_s if fresh else 0.0}
