"""How a budget splits into chunks of PPO updates, and when a longer run holds a shorter.

A chunk is the unit of compiled work (one ``Trainer.advance``) and one learning-curve
point; the cascade is the first chunks of the full run.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from limen.core.task import Budget
from limen.training.config import PPOConfig


class Plan(NamedTuple):
    chunks: int
    updates_per_chunk: int
    cascade_chunks: int  # chunks trained before the cascade's gate reads the curve


def plan(budget: Budget, rollouts: int = 1) -> Plan:
    """Chunks, updates per chunk and the cascade's chunk count for a budget."""
    per_update = budget.num_envs * budget.num_steps * rollouts
    total_updates = max(1, round(budget.full_steps / per_update))
    chunks = max(1, min(budget.chunks, total_updates))
    updates_per_chunk = math.ceil(total_updates / chunks)
    cascade = round(budget.cascade_steps / (updates_per_chunk * per_update))
    return Plan(chunks, updates_per_chunk, min(max(cascade, 1), chunks))


def rounding(budget: Budget, rollouts: int = 1) -> list[str]:
    """What the budget's step counts become once split into whole chunks of whole PPO
    updates, said where it differs ("--full-steps 20,000 trains 20,480 ..."): the numbers
    a run prints and records are these, not the ones asked for."""
    c = plan(budget, rollouts)
    per_update = budget.num_envs * budget.num_steps * rollouts
    chunk = c.updates_per_chunk * per_update
    how = (f"{{}} chunk(s) of {chunk:,} steps ({c.updates_per_chunk} update(s) of "
           f"{budget.num_envs} envs x {budget.num_steps} steps"
           + (f" x {rollouts} rollouts" if rollouts > 1 else "") + ")")
    said = []
    if c.chunks * chunk != budget.full_steps:
        said.append(f"--full-steps {budget.full_steps:,} trains {c.chunks * chunk:,} steps "
                    f"per seed: " + how.format(c.chunks))
    if c.cascade_chunks < c.chunks and c.cascade_chunks * chunk != budget.cascade_steps:
        said.append(f"--cascade-steps {budget.cascade_steps:,} gates at "
                    f"{c.cascade_chunks * chunk:,} steps: " + how.format(c.cascade_chunks))
    return said


def prefix_checkpoint(shorter: Budget, longer: Budget, cfg: PPOConfig) -> int | None:
    """The checkpoint (chunks done) at which a ``longer`` training on the same seeds has
    done exactly the whole ``shorter`` one, or None. It needs a learning rate that does not
    anneal (the schedule spans the whole run) and chunks of the same size: then one 2x
    re-training also gives the 1x result on its seeds (``limen eval --longer 2``)."""
    same = ("num_envs", "num_steps", "seeds", "eval_episodes")
    if cfg.anneal_lr or any(getattr(shorter, k) != getattr(longer, k) for k in same):
        return None
    k = cfg.rollouts_per_update
    (c1, u1, _), (c2, u2, _) = plan(shorter, k), plan(longer, k)
    return c1 if u1 == u2 and c1 <= c2 else None
