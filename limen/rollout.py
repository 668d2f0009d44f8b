"""Run a trained policy with its φ, recording every step, as a robot would.

For MuJoCo tasks the physics is the task's native simulator (``task.native()``:
``mujoco.mj_step``, float64); for JAX-only tasks (the gridworlds) it is the task's
own ``step``, jitted, one call per step. Either way φ and R are the interface
programs, jitted once and called on the state rebuilt from each step's raw record
(``task.state_from_raw``), and the policy is the NumPy one of :mod:`limen.policy`.
The episode's randomness (push plan, target trajectory, grid layout) comes from the
JAX task's ``reset`` for the same seed.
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


class JaxSim:
    """The native-simulator protocol (``reset(state)``, ``step(action)``) over a task's
    pure-JAX ``step``, for tasks without a plain-MuJoCo simulator."""

    def __init__(self, task):
        import jax

        if task.raw_from_state is None or task.state_from_raw is None:
            raise ValueError(f"task {task.name} has no raw-state hooks: it cannot be rolled out")
        self.task = task
        self._step = jax.jit(lambda s, a: task.step(None, s, a))
        self.state = None

    def reset(self, state) -> dict:
        self.state = state
        return self.task.raw_from_state(state)

    def step(self, action) -> tuple[dict, bool]:
        out = self._step(self.state, action)
        self.state = out.state
        return self.task.raw_from_state(out.state), bool(out.done)


def rollout(task, interface: Interface, policy, steps: int | None = None,
            seed: int = 0, sample: bool | None = None) -> Trajectory:
    """One episode of ``policy`` (anything with ``act(obs[, rng]) -> action``) on ``task``.
    ``sample`` draws discrete actions from the policy (default: for discrete tasks, as
    their success is measured); continuous actions are always the mean."""
    import jax

    observe, reward = interface_functions(task, interface)
    sim = task.native() if task.native is not None else JaxSim(task)
    raw = sim.reset(jax.jit(task.reset)(jax.random.key(seed)))
    rng = np.random.default_rng(seed) if (task.discrete if sample is None else sample) else None
    records, obs, actions, rewards = [raw], [], [], []
    for _ in range(steps or task.max_steps):
        state = task.state_from_raw(raw)
        o = np.asarray(observe(state), np.float32)
        if task.discrete:
            a = np.asarray(policy.act(o, rng) if rng is not None else policy.act(o),
                           np.int32).reshape(())
        else:
            a = np.clip(np.asarray(policy.act(o), np.float32), -1.0, 1.0)
        nxt, done = sim.step(a)
        rewards.append(float(reward(state, a, task.state_from_raw(nxt))))
        obs.append(o)
        actions.append(a)
        records.append(nxt)
        raw = nxt
        if done:
            break
    stacked = {k: np.stack([np.asarray(r[k]) for r in records]) for k in records[0]}
    action = np.stack(actions)
    if task.score_raw is not None:
        metric = task.score_raw(stacked)
    else:
        metric = {"success": bool(task.success_from_raw({**stacked, "action": action}))}
    return Trajectory(stacked, np.stack(obs), action, np.asarray(rewards, np.float32),
                      bool(metric["success"]), metric)
