"""Run a trained policy with its φ, recording every step, as a robot would.

For MuJoCo tasks the physics is the task's native simulator (``task.native()``:
``mujoco.mj_step``, float64); for JAX-only tasks (the gridworlds) it is the task's
own ``step``, jitted, one call per step. Either way φ and R are the interface
programs, jitted once and called on the state rebuilt from each step's raw record
(``task.state_from_raw``), and the policy is the NumPy one of :mod:`limen.training.policy`.
The episode's randomness (push plan, target trajectory, grid layout) comes from the
JAX task's ``reset`` for the same seed. In robot mode (limen/core/mode.py) φ reads the
sensors: the native state's true readings plus the sensor errors that the JAX task
draws for the same seed (``limen.core.sensors.ErrorStream``).
"""

from __future__ import annotations

import numpy as np

from limen.rosio.bags import Trajectory
from limen.core.interface import Interface


def interface_functions(task, interface: Interface):
    """φ and R of an interface as jitted functions of one state (float32 out): the graphs
    its tracing process exports (limen/safety/graphs.py), so no candidate Python runs
    here. In robot mode φ takes what ``task.sense`` gives (a :class:`Sensed`)."""
    import jax

    from limen.safety.graphs import abstract_transitions, traced_interface

    checked = traced_interface(task, interface, abstract_transitions(task))
    phi = checked.reads if checked.reads is not None else checked.get_observation
    phi_fn = jax.jit(lambda s: phi(s).reshape(-1))
    return phi_fn, jax.jit(checked.compute_reward)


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


class Episode:
    """One episode stepped action by action, from the JAX task's ``reset`` for ``seed``,
    in the task's native simulator (or :class:`JaxSim`). :func:`rollout` drives it with a
    policy; the ``sim`` node's external-control mode with the actions a robot-side
    policy publishes, so both step the same way."""

    def __init__(self, task, seed: int = 0, steps: int | None = None):
        import jax

        self.task = task
        self.sim = task.native() if task.native is not None else JaxSim(task)
        self.start = jax.jit(task.reset)(jax.random.key(seed))  # the episode's randomness
        self.raw = self.sim.reset(self.start)
        self.records, self.actions = [self.raw], []
        self.max_steps = steps or task.max_steps
        self.done = False

    def coerce(self, action) -> np.ndarray:
        """An action as the simulator takes it: int32 scalar (discrete) or float32 in [-1, 1]."""
        if self.task.discrete:
            return np.asarray(action, np.int32).reshape(())
        a = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
        if a.shape != (self.task.action_dim,):
            raise ValueError(f"action has shape {a.shape}, the task takes ({self.task.action_dim},)")
        return a

    def step(self, action) -> tuple[np.ndarray, dict]:
        """Apply one action; (the action as applied, the next raw state)."""
        if self.done:
            raise RuntimeError("the episode is over")
        a = self.coerce(action)
        nxt, done = self.sim.step(a)
        self.actions.append(a)
        self.records.append(nxt)
        self.raw = nxt
        self.done = bool(done) or len(self.actions) >= self.max_steps
        return a, nxt

    def outcome(self) -> tuple[dict, np.ndarray, dict]:
        """(raw (T+1, ...), actions (T, ...), the task's summary with ``success``)."""
        task = self.task
        stacked = {k: np.stack([np.asarray(r[k]) for r in self.records]) for k in self.records[0]}
        action = np.stack(self.actions)
        if task.score_raw is not None:
            metric = task.score_raw(stacked)
        else:
            metric = {"success": bool(task.success_from_raw({**stacked, "action": action}))}
        return stacked, action, metric


def rollout(task, interface: Interface, policy, steps: int | None = None,
            seed: int = 0, sample: bool | None = None, functions=None) -> Trajectory:
    """One episode of ``policy`` (anything with ``act(obs[, rng]) -> action``) on ``task``.
    ``sample`` draws discrete actions from the policy (default: for discrete tasks, as
    their success is measured); continuous actions are always the mean. ``functions``:
    :func:`interface_functions` of ``interface``, for many episodes of one interface."""
    phi_fn, reward = functions or interface_functions(task, interface)
    episode = Episode(task, seed, steps)
    sense = Sensing(task, episode.start) if task.sense is not None else None
    rng = np.random.default_rng(seed) if (task.discrete if sample is None else sample) else None
    obs, rewards = [], []
    while not episode.done:
        state = task.state_from_raw(episode.raw)
        o = np.asarray(phi_fn(sense.read(state) if sense else state), np.float32)
        a, nxt = episode.step(policy.act(o, rng) if rng is not None else policy.act(o))
        rewards.append(float(reward(state, a, task.state_from_raw(nxt))))
        obs.append(o)
    if sense is not None:
        sense.read(task.state_from_raw(episode.raw))  # the final state's readings too
    stacked, action, metric = episode.outcome()
    return Trajectory(stacked, np.stack(obs), action, np.asarray(rewards, np.float32),
                      bool(metric["success"]), metric=metric,
                      sensed=sense.stacked() if sense else None)


class Sensing:
    """Robot mode's sensors on a native episode: each state's true readings (float64) plus
    the errors the JAX task drew for the episode, step by step; a record of them all."""

    def __init__(self, task, start_state):
        from limen.core.sensors import SENSOR_STATE_KEY, ErrorStream

        self.task = task
        self.errors = ErrorStream(task.sensors, start_state.sim[SENSOR_STATE_KEY],
                                  float(task.constants["CTRL_DT"]))
        self.lag = bool(start_state.sim.get("lag", False))  # φ reads one step late
        self.records: list[dict] = []
        self.fresh = None

    def read(self, state):
        """What φ receives in ``state`` (the next step's, in order from the reset)."""
        from limen.core.sensors import true_readings
        from limen.core.mode import Sensed

        err = self.errors.at(len(self.records))
        truth = true_readings(self.task.sensors, state, np)
        values = {n: (np.asarray(v, np.float64) + err[n]).astype(np.float32)
                  for n, v in truth.items()}
        seen = self.fresh if self.lag and self.fresh is not None else values
        self.fresh = values
        self.records.append(seen)
        return Sensed(seen)

    def stacked(self) -> dict:
        return {n: np.stack([r[n] for r in self.records]) for n in self.records[0]}
