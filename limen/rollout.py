"""Run a trained policy with its φ in plain MuJoCo, recording every step.

The physics is the task's native simulator (``task.native()``: ``mujoco.mj_step``,
float64); φ and R are the interface programs, jitted once and called on the state
rebuilt from each step's raw record (``task.state_from_raw``), exactly as a
robot-side node would. The episode's randomness (push plan, target trajectory) comes
from the JAX task's ``reset`` for the same seed, so the native episode is the one
MJX would simulate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from limen.program import OBS_FN, REWARD_FN, Interface, load_function


@dataclass
class Trajectory:
    """``raw[k]`` is (T+1, ...): ``raw[k][t]`` is the state action ``t`` was taken in and
    ``raw[k][T]`` the final state. ``obs`` (T, obs_dim) float32 is φ of the states
    acted in, ``action`` (T, action_dim) the actions applied, ``reward`` (T,) R's value."""

    raw: dict
    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    success: bool
    metric: dict  # the task's summary (task.score_raw), success included


def interface_functions(task, interface: Interface):
    """φ and R of an interface as jitted functions of one state (float32 out)."""
    import jax
    import jax.numpy as jnp

    obs_fn = load_function(interface.observation, "observation", OBS_FN, task.constants)
    rew_fn = load_function(interface.reward, "reward", REWARD_FN, task.constants)
    observe = jax.jit(lambda s: jnp.asarray(obs_fn(s), jnp.float32).reshape(-1))
    reward = jax.jit(lambda s, a, n: jnp.reshape(rew_fn(s, a, n), ()).astype(jnp.float32))
    return observe, reward


def rollout(task, interface: Interface, policy, steps: int | None = None,
            seed: int = 0) -> Trajectory:
    """One episode of ``policy`` (anything with ``act(obs) -> action``) on ``task``."""
    import jax

    if task.native is None:
        raise ValueError(f"task {task.name} has no native simulator")
    observe, reward = interface_functions(task, interface)
    sim = task.native()
    raw = sim.reset(jax.jit(task.reset)(jax.random.key(seed)))
    records, obs, actions, rewards = [raw], [], [], []
    for _ in range(steps or task.max_steps):
        state = task.state_from_raw(raw)
        o = np.asarray(observe(state), np.float32)
        a = np.asarray(policy.act(o), np.float32)
        nxt, done = sim.step(a)
        rewards.append(float(reward(state, a, task.state_from_raw(nxt))))
        obs.append(o)
        actions.append(np.clip(a, -1.0, 1.0))
        records.append(nxt)
        raw = nxt
        if done:
            break
    stacked = {k: np.stack([np.asarray(r[k]) for r in records]) for k in records[0]}
    metric = task.score_raw(stacked)
    return Trajectory(stacked, np.stack(obs), np.stack(actions), np.asarray(rewards, np.float32),
                      bool(metric["success"]), metric)
