"""The embedded default mutator: real program edits without a language model.

It edits a genome (which features φ concatenates, which reward terms R sums and
their weights) and renders it to source through the task family's library, so its
output is ordinary code that goes through the same checks as an LLM's. Operators:
add / remove a feature, change the view size, add / remove / re-weight a reward
term, and cross over with a top performer. A parent it did not write (the task
default, or an LLM candidate) starts from the default genome.
"""

from __future__ import annotations

import copy
import random

from limen.mutators import mujoco_genes, xland_genes
from limen.mutators.base import MutationContext, Proposal
from limen.core.interface import Interface

LIBRARIES = {"xland": xland_genes, "mujoco": mujoco_genes}
MIN_W, MAX_W = 1e-3, 50.0


def _genome_of(record: dict | None):
    meta = (record or {}).get("meta") or {}
    return copy.deepcopy(meta.get("genome")) if meta.get("genome") else None


class OfflineMutator:
    name = "offline"

    def __init__(self, max_ops: int = 3):
        self.max_ops = max_ops

    def library(self, task):
        if task.family not in LIBRARIES:
            raise ValueError(f"the offline mutator has no feature library for task family "
                             f"{task.family!r} (task {task.name}); use an LLM mutator")
        return LIBRARIES[task.family]

    def propose(self, ctx: MutationContext) -> Proposal:
        lib = self.library(ctx.task)
        hints = ctx.task.offline
        rng = ctx.rng
        genome = _genome_of(ctx.parent) or lib.default_genome(hints)
        original = copy.deepcopy(genome)
        ops = []
        for _ in range(1 + sum(rng.random() < 0.5 for _ in range(self.max_ops - 1))):
            op = self._one(genome, lib, hints, ctx, rng, original)
            if op:
                ops.append(op)
        # A child equal to its parent would be evaluated for nothing: force one edit.
        fallbacks = [self._add_feature, self._add_term, self._reweight, self._remove_feature]
        if ctx.evolve == "reward":
            fallbacks = [self._add_term, self._reweight, self._remove_term]
        elif ctx.evolve == "obs":
            fallbacks = [self._add_feature, self._remove_feature, self._resize_view]
        for fallback in fallbacks:
            if genome != original:
                break
            op = fallback(genome, lib, hints, rng, original)
            if op:
                ops.append(op)
        if genome == original:
            ops.append("no-op")
        source = lib.render(genome, hints)
        note = "; ".join(ops)
        return Proposal(Interface(source, source), note, {"genome": genome, "ops": ops})

    # --- operators: each edits the genome in place and says what it did, or returns None

    def _one(self, genome, lib, hints, ctx, rng, parent):
        obs_ops = [(self._add_feature, 3), (self._remove_feature, 1), (self._resize_view, 1)]
        reward_ops = [(self._add_term, 3), (self._remove_term, 1), (self._reweight, 2)]
        ops = {"obs": obs_ops, "reward": reward_ops}.get(
            ctx.evolve, obs_ops + reward_ops + [(self._crossover, 1)])
        fns, weights = zip(*ops)
        fn = rng.choices(fns, weights)[0]
        if fn is self._crossover:
            return fn(genome, ctx, rng)
        return fn(genome, lib, hints, rng, parent)

    # ``parent`` is the genome the proposal started from. Adding only what it lacked and
    # removing only what it had, no proposal is "+reward x; -reward x" (a child that
    # differs from its parent by less than its note says).

    @staticmethod
    def _add_feature(genome, lib, hints, rng, parent):
        missing = [f for f in lib.feature_names(hints)
                   if f not in genome["obs"] and f not in parent["obs"]]
        views = [f for f in genome["obs"] if f.startswith(("view", "seen"))]
        if views:  # one local view is enough; resizing is its own operator
            missing = [f for f in missing if not f.startswith(("view", "seen"))]
        if not missing:
            return None
        f = rng.choice(missing)
        genome["obs"].append(f)
        return f"+obs {f}"

    @staticmethod
    def _remove_feature(genome, lib, hints, rng, parent):
        removable = [f for f in genome["obs"] if f in parent["obs"]]
        if len(genome["obs"]) < 2 or not removable:
            return None
        f = rng.choice(removable)
        genome["obs"].remove(f)
        return f"-obs {f}"

    @staticmethod
    def _resize_view(genome, lib, hints, rng, parent):
        if not hasattr(lib, "VIEW_SIZES"):
            return None
        views = [f for f in genome["obs"] if f.startswith(("view", "seen"))]
        if not views:
            return None
        old = rng.choice(views)
        kind = rng.choice(["view", "seen"])
        new = f"{kind}{rng.choice([k for k in lib.VIEW_SIZES])}"
        if new == old or new in genome["obs"]:
            return None
        genome["obs"][genome["obs"].index(old)] = new
        return f"obs {old}->{new}"

    @staticmethod
    def _add_term(genome, lib, hints, rng, parent):
        missing = [t for t in lib.reward_terms(hints)
                   if t not in genome["reward"] and t not in parent["reward"]]
        if not missing:
            return None
        t = rng.choice(missing)
        genome["reward"][t] = lib.reward_terms(hints)[t]
        return f"+reward {t}"

    @staticmethod
    def _remove_term(genome, lib, hints, rng, parent):
        removable = [t for t in genome["reward"] if (t not in ("sparse", "success")
                     or ("sparse" in genome["reward"] and "success" in genome["reward"]))
                     and t in parent["reward"]]
        if len(genome["reward"]) < 2 or not removable:
            return None
        t = rng.choice(removable)
        del genome["reward"][t]
        return f"-reward {t}"

    @staticmethod
    def _reweight(genome, lib, hints, rng, parent):
        t = rng.choice(sorted(genome["reward"]))
        factor = rng.choice([0.25, 0.5, 2.0, 4.0])
        w = min(max(genome["reward"][t] * factor, MIN_W), MAX_W)
        genome["reward"][t] = float(f"{w:.4g}")
        return f"reward {t} x{factor}"

    @staticmethod
    def _crossover(genome, ctx, rng):
        mates = [g for g in (_genome_of(r) for r in ctx.top) if g and g != genome]
        if not mates:
            return None
        mate = rng.choice(mates)
        extra = [f for f in mate["obs"] if f not in genome["obs"]]
        taken = [f for f in extra if rng.random() < 0.5]
        genome["obs"] += taken
        for t, w in mate["reward"].items():
            if t not in genome["reward"] and rng.random() < 0.5:
                genome["reward"][t] = w
        return f"crossover (+{len(taken)} features)"
