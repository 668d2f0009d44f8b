"""The fixed inner loop's entry: ``make_trainer`` builds the trainer ``cfg.network``
names, and ``compile_trainer`` compiles it ahead of time.

A ``Trainer`` (``limen.training.assemble``) holds four jitted functions over a batch of
seeds: ``init(keys)``, ``advance(runner)`` (one chunk of PPO updates, env step + φ + R +
update in one graph, then the task's success metric on fresh evaluation episodes), and
the same two halves apart, ``train(runner)`` and ``evaluate(runner)``, which
``compile_trainer`` compiles side by side.
"""

from __future__ import annotations

import os
import time

import jax

from limen.core.task import Budget, Task
from limen.training.assemble import Trainer
from limen.training.config import PPOConfig, check_config
from limen.training.gru_trainer import make_gru_trainer
from limen.training.mlp_trainer import make_mlp_trainer

TRAINERS = {"mlp": make_mlp_trainer, "gru": make_gru_trainer}  # by PPOConfig.network


def make_trainer(task: Task, phi, reward, obs_dim: int, budget: Budget,
                 cfg: PPOConfig = PPOConfig(), privileged_dim: int = 0,
                 genes: bool = False) -> Trainer:
    """The trainer of φ (``phi``, ``obs_dim`` values) and R (``reward``) on ``task``.
    ``privileged_dim``: ``phi`` appends that many values that only the critic reads
    (robot mode's asymmetric actor-critic; the MLP trainer only). ``genes``: a genome
    trainer, φ and R taking a genome as data (limen/genomes/; the MLP trainer only)."""
    check_config(task, cfg)
    if genes and cfg.network != "mlp":
        raise ValueError(f"genomes as data (--batch) need the MLP trainer, not network "
                         f"{cfg.network!r}")
    if genes:
        return make_mlp_trainer(task, phi, reward, obs_dim, budget, cfg, privileged_dim,
                                genes=True)
    if not privileged_dim:
        return TRAINERS[cfg.network](task, phi, reward, obs_dim, budget, cfg)
    if cfg.network != "mlp":
        raise ValueError(f"robot mode's privileged critic needs the MLP trainer, not "
                         f"network {cfg.network!r}")
    return make_mlp_trainer(task, phi, reward, obs_dim, budget, cfg, privileged_dim)


def compile_threads() -> int:
    """Graphs compiled at once: ``LIMEN_COMPILE_THREADS``, else 3 where cores are spare (the
    GPU machine's 16) and 1 on small CPUs, where the threads only contend."""
    return max(1, int(os.environ.get("LIMEN_COMPILE_THREADS")
                      or (3 if (os.cpu_count() or 1) >= 6 else 1)))


def compile_trainer(trainer: Trainer, keys):
    """Compile ahead of time, so compile and run seconds are measured apart.

    ``init``, one chunk of training and the evaluation are three graphs compiled at once
    in threads (XLA compiles off the GIL): a candidate waits for the largest, not the sum.
    Returns ``(init, advance, runner, seconds)``; ``advance(runner)`` runs the compiled
    chunk then the evaluation, as ``trainer.advance`` does in one graph.
    """
    from concurrent.futures import ThreadPoolExecutor

    t0 = time.perf_counter()
    if trainer.train is None or trainer.evaluate is None:  # a trainer with one graph only
        init = trainer.init.lower(keys).compile()
        runner = init(keys)
        return init, trainer.advance.lower(runner).compile(), runner, time.perf_counter() - t0
    shapes = jax.eval_shape(trainer.init, keys)
    lowered = [trainer.init.lower(keys), trainer.train.lower(shapes),
               trainer.evaluate.lower(shapes)]
    with ThreadPoolExecutor(compile_threads()) as pool:
        init, train, evaluate = pool.map(lambda low: low.compile(), lowered)
    runner = init(keys)

    def advance(runner):
        runner, m = train(runner)
        key, e = evaluate(runner)
        return runner._replace(key=key), {**e, **m}

    return init, advance, runner, time.perf_counter() - t0
