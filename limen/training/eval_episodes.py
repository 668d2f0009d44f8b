"""The evaluation after every chunk: fresh episodes with the current policy, each run to
its end or the task's step limit, scored by the task's success and error, never by the
evolved reward."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from limen.training.rollout import Envs


def success_gain(envs: Envs, cfg):
    """What one eval step adds to an episode's success (see ``PPOConfig.success_rule``):
    ``gain(metric, length, last, ended, live)``."""
    task = envs.task
    if cfg.success_rule == "before_limit":  # the reference: ended before the step limit
        return lambda metric, length, last, ended, live: ended * (length < task.max_steps)
    if cfg.success_rule == "step_fraction":
        v_step_success = jax.vmap(task.step_success)
        return lambda metric, length, last, ended, live: (
            live * v_step_success(metric, length, last) / task.max_steps)
    return lambda metric, length, last, ended, live: ended * envs.success(metric, length, last)


def evaluate_episodes(envs: Envs, cfg, n: int, key, act, memory=(),
                      remember=lambda memory, state, action, next_state: memory):
    """Mean success, episode length and task error over ``n`` fresh episodes.

    ``act(memory, obs, key) -> (env action, memory)`` is the policy; a recurrent one
    starts every episode from ``memory`` and learns of each step through ``remember``.
    An episode still running at the step limit counts with what it has so far.
    """
    task, gain = envs.task, success_gain(envs, cfg)
    k_reset, key = jax.random.split(key)
    state = envs.reset(k_reset, n)
    obs, _ = envs.observations(state)
    zeros = jnp.zeros((n,), jnp.float32)
    init = (state, obs, key, memory, jnp.zeros((n, task.metric_size)), zeros, zeros, zeros,
            zeros, zeros)

    def body(carry, _):
        state, obs, key, memory, metric, length, over, won, ep_len, err = carry
        key, k_act, k_step = jax.random.split(key, 3)
        action, memory = act(memory, obs, k_act)
        out = envs.step(k_step, state, action)
        memory = remember(memory, state, action, out.state)
        live = 1.0 - over  # an episode is scored once: steps after its end count for nothing
        metric = metric + out.metric * live[:, None]
        length = length + live
        ended = out.done.astype(jnp.float32) * live
        won = won + gain(metric, length, out.metric, ended, live)
        ep_len = ep_len + ended * length
        err = err + ended * envs.error(metric, length)
        obs, _ = envs.observations(out.state)
        return (out.state, obs, key, memory, metric, length, jnp.maximum(over, ended), won,
                ep_len, err), None
    carry, _ = jax.lax.scan(body, init, None, task.max_steps)
    metric, length, over, won, ep_len, err = carry[4:]
    ep_len = ep_len + (1.0 - over) * length
    err = err + (1.0 - over) * envs.error(metric, length)
    return jnp.mean(won), jnp.mean(ep_len), jnp.mean(err)
