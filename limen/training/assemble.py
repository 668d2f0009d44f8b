"""Both trainers' last step: one seed's ``init``, ``update`` and ``evaluate`` become the
jitted functions of a ``Trainer``, mapped over the seeds.

A chunk is ``updates_per_chunk`` updates in one ``lax.scan``; the same compiled chunk
serves every chunk of the run, so a candidate compiles once whatever its budget.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from limen.core.task import Budget, Task
from limen.training.plan import Plan


class Trainer(NamedTuple):
    init: Any  # keys (S, 2) -> Runner batched over seeds
    advance: Any  # Runner -> (Runner, metrics per seed): train then evaluate, one graph
    chunks: int
    cascade_chunks: int
    steps_per_chunk: int
    train: Any = None  # Runner -> (Runner, training metrics): the chunk's updates alone
    evaluate: Any = None  # Runner -> (next key, eval metrics): fresh episodes alone


def update_metrics(stats, v_loss, entropy):
    """One update's row of training metrics, as ``assemble`` reads it: episodes ended,
    won and their return (sums over the update's steps), the non-finite φ and R
    fractions, the value loss and the entropy (means)."""
    s = stats.sum(0)
    return jnp.concatenate([s[:3], stats[:, 3:].mean(0),
                            jnp.stack([v_loss.mean(), entropy.mean()])])


def chunk_metrics(m) -> dict:
    """A chunk's training metrics from its updates' rows (``update_metrics``)."""
    episodes = m[:, 0].sum()
    return {
        "train_success": m[:, 1].sum() / jnp.maximum(episodes, 1.0),
        "train_return": m[:, 2].sum() / jnp.maximum(episodes, 1.0),
        "train_episodes": episodes,
        "nonfinite_obs": m[:, 3].mean(),
        "nonfinite_reward": m[:, 4].mean(),
        "value_loss": m[:, 5].mean(),
        "entropy": m[:, 6].mean(),
    }


def eval_metrics(task: Task, success, length, error) -> dict:
    out = {"eval_success": success, "eval_length": length}
    if task.episode_error is not None:
        out["eval_error"] = error
    return out


def _unless_idle(fn, keep: bool = True):
    """``fn(runner)`` where ``runner.genes.active``, else the runner (``keep``; else its key)
    and zeros shaped as ``fn``'s metrics. Mapped over seeds it is a branch that skips the
    work; vmapped it is a select, and the work is done and dropped."""
    def run(runner):
        shapes = jax.eval_shape(fn, runner)
        def idle(r):
            first = r if keep else r.key
            return first, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes[1])
        return jax.lax.cond(runner.genes.active, fn, idle, runner)
    return run


def seed_map(mode: str):
    """How one seed's function runs over all seeds (``PPOConfig.seed_batching``)."""
    if mode == "auto":
        mode = "map" if jax.default_backend() == "cpu" else "vmap"
    if mode == "vmap":
        return jax.vmap
    if mode == "map":
        return lambda fn: (lambda xs: jax.lax.map(fn, xs))
    raise ValueError(f"seed_batching must be auto, vmap or map, not {mode!r}")


def assemble(task: Task, cfg, budget: Budget, steps: Plan, init_one, update,
             evaluate, skip_idle: bool = False) -> Trainer:
    """The trainer of one seed's ``init_one(key) -> runner``, ``update(runner, _) ->
    (runner, update_metrics row)`` and ``evaluate(runner, key) -> (success, length,
    error)``. ``skip_idle``: a runner whose ``genes.active`` is False is passed through
    untouched, with zero metrics (a genome trainer's empty batch slot)."""
    def train_one(runner):
        runner, m = jax.lax.scan(update, runner, None, steps.updates_per_chunk)
        return runner, chunk_metrics(m)

    def eval_one(runner):
        """The runner's next key and the eval metrics (reads the runner, does not donate it)."""
        key, k_eval = jax.random.split(runner.key)
        return key, eval_metrics(task, *evaluate(runner, k_eval))

    if skip_idle:
        train_one, eval_one = _unless_idle(train_one), _unless_idle(eval_one, keep=False)

    def advance_one(runner):
        runner, m = train_one(runner)
        key, e = eval_one(runner)
        return runner._replace(key=key), {**e, **m}

    over_seeds = seed_map(cfg.seed_batching)
    steps_per_chunk = (steps.updates_per_chunk * budget.num_envs * budget.num_steps
                       * cfg.rollouts_per_update)
    return Trainer(jax.jit(over_seeds(init_one)),
                   jax.jit(over_seeds(advance_one), donate_argnums=0),
                   steps.chunks, steps.cascade_chunks, steps_per_chunk,
                   jax.jit(over_seeds(train_one), donate_argnums=0),
                   jax.jit(over_seeds(eval_one)))
