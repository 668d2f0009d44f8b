"""What both trainers step: the task's environments in a batch, with the candidate's φ
and R, and the runner that carries them (and the episodes' running totals) from one
step to the next.

φ and R are evolved programs: a NaN or inf they produce is replaced by 0, so training
goes on, and counted (the ``nonfinite_obs`` and ``nonfinite_reward`` curves).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from limen.core.task import Task


def finite(x):
    """``x`` with its non-finite values zeroed, and where they were."""
    ok = jnp.isfinite(x)
    return jnp.where(ok, x, 0.0), ~ok


def tree_where(cond, a, b):
    """``a`` where ``cond`` (one flag per environment) is true, else ``b``, leaf by leaf."""
    def pick(x, y):
        c = jnp.reshape(cond, cond.shape + (1,) * (x.ndim - cond.ndim))
        return jnp.where(c, x, y)
    return jax.tree.map(pick, a, b)


class Envs(NamedTuple):
    """A task and one candidate's φ and R over a batch of environments (leading axis)."""

    task: Task
    phi_one: Callable  # φ(state)
    reward_one: Callable  # R(state, action, next_state)

    def with_genes(self, genes) -> "Envs":
        """These environments with φ(state, genes) and R(s, a, s', genes) bound to one
        genome (a genome trainer's φ and R take the genes as data; limen/genomes/)."""
        if genes is None:
            return self
        phi, reward = self.phi_one, self.reward_one
        return self._replace(phi_one=lambda s: phi(s, genes),
                             reward_one=lambda s, a, n: reward(s, a, n, genes))

    def reset(self, key, n: int):
        return jax.vmap(self.task.reset)(jax.random.split(key, n))

    def step(self, key, state, action):
        keys = jax.random.split(key, action.shape[0])
        return jax.vmap(self.task.step)(keys, state, action)

    def observations(self, state):
        """φ of each state, and whether any of its values was non-finite."""
        obs, bad = finite(jax.vmap(self.phi_one)(state))
        return obs, jnp.any(bad, axis=-1)

    def reward(self, state, action, next_state):
        """R of each transition, and whether it was non-finite."""
        return finite(jax.vmap(self.reward_one)(state, action, next_state))

    def success(self, metric, length, last):
        return jax.vmap(self.task.success)(metric, length, last)

    def error(self, metric, length):
        """Each episode's task error (zeros where the task defines none)."""
        if self.task.episode_error is None:
            return jnp.zeros_like(length)
        return jax.vmap(self.task.episode_error)(metric, jnp.maximum(length, 1.0))


class Runner(NamedTuple):
    """One seed's training state (``Trainer.init`` batches it over seeds)."""

    params: Any
    opt_state: Any
    env_state: Any
    obs: jax.Array  # φ of env_state, the next step's input
    key: jax.Array
    ep_return: jax.Array  # the running episodes' evolved return, metric sum and length
    ep_metric: jax.Array
    ep_len: jax.Array
    obs_stats: Any = None  # MLP: running (mean, var, count) of φ, read where it normalises
    hidden: Any = None  # GRU: (E, H) memory before the next step
    prev_action: Any = None  # GRU: (E,) int32, the last action taken
    prev_reward: Any = None  # GRU: (E,) float32, the last evolved reward
    genes: Any = None  # a genome trainer's: the genome φ and R read (limen/genomes/library.py)


def start_runner(envs: Envs, params, opt_state, k_env, key, n: int, **network) -> Runner:
    """A runner on ``n`` fresh episodes; ``network`` sets the network's own fields."""
    env_state = envs.reset(k_env, n)
    obs, _ = envs.observations(env_state)
    zeros = jnp.zeros((n,), jnp.float32)
    return Runner(params, opt_state, env_state, obs, key, zeros,
                  jnp.zeros((n, envs.task.metric_size), jnp.float32), zeros, **network)


def step_envs(envs: Envs, runner: Runner, action, k_step, k_reset):
    """Every environment one step on under ``action``, a fresh episode where one ended.

    Returns the runner with its environment fields moved on (not its key), the task's
    ``EnvStep``, the evolved reward, ``done`` as floats and the step's stats: episodes
    ended, won, their return, and the non-finite φ and R fractions.
    """
    out = envs.step(k_step, runner.env_state, action)
    r, r_bad = envs.reward(runner.env_state, action, out.state)
    next_state = tree_where(out.done, envs.reset(k_reset, action.shape[0]), out.state)
    next_obs, obs_bad = envs.observations(next_state)
    ep_return = runner.ep_return + r
    ep_metric = runner.ep_metric + out.metric
    ep_len = runner.ep_len + 1
    won = envs.success(ep_metric, ep_len, out.metric)
    done = out.done.astype(jnp.float32)
    stats = jnp.stack([jnp.sum(done), jnp.sum(done * won), jnp.sum(done * ep_return),
                       jnp.mean(obs_bad), jnp.mean(r_bad)])
    keep = 1.0 - done  # the episodes that ended start again from zero
    runner = runner._replace(env_state=next_state, obs=next_obs, ep_return=ep_return * keep,
                             ep_metric=ep_metric * keep[:, None], ep_len=ep_len * keep)
    return runner, out, r, done, stats
