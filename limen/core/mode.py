"""Observe modes: what φ may read. ``sim`` (the paper's setting, the default): the whole
simulator state. ``robot``: only the sensors the task's robot has, as its sensor model
reads them (``limen.core.sensors``), so an interface evolved there can run on the
robot. The reward and the success metric read the full state in both.

``robot_task(task)`` is the same task in robot mode: reset and step carry the sensor
error state in ``state.sim["sensors"]``, ``task.sense(state)`` is what φ receives
(:class:`Sensed`), the default φ is the task's robot default, the offline hints draw φ
from sensor features only, and ``task.privileged_observation`` (the sim default φ) is
what the critic sees besides φ. Gridworlds observe their whole state either way.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from limen.core.sensors import (SENSOR_STATE_KEY, advance_errors, check_sensors,
                                     initial_errors, readings, sensor_table)

OBSERVE_MODES = ("sim", "robot")
SENSOR_KEY_SALT = 0x5E45  # the sensor errors' key: fold_in(the episode's key, this)
ROBUST_KEY_SALT = 0xD1A5  # the episode's dynamics and latency
LATENCY_P = 0.5  # episodes whose φ reads the readings of one control step before


class NotSensed(AttributeError):
    """φ asked a robot-mode state for something that is not a sensor."""


class Sensed(NamedTuple):
    """What φ receives in robot mode: ``state.sensors[name]``, nothing else."""

    sensors: dict

    def __getattr__(self, name):  # only for names a Sensed does not have
        if name.startswith("__"):
            raise AttributeError(name)
        raise NotSensed(name)


def check_mode(observe: str) -> None:
    if observe not in OBSERVE_MODES:
        raise ValueError(f"unknown observe mode {observe!r}: sim or robot")


def sensor_list(sensors: dict) -> str:
    return ", ".join(f"{n} {tuple(s.shape)}" for n, s in sensors.items())


def not_sensed_message(what: str, sensors: dict, error: Exception, reads=()) -> str:
    """Why a robot-mode φ failed on a state field: the fields it read (``reads``, from
    :func:`simulator_reads`), and the sensors it may read instead."""
    if isinstance(error, KeyError):
        field = f'state.sensors[{error.args[0]!r}]'
        why = "which is not a sensor of this robot"
    else:
        field = ", ".join(reads) if reads else f"state.{error.args[0]}"
        why = "simulator state that the robot does not sense"
    return (f"{what} reads {field}, {why}. In robot mode φ reads only state.sensors[name], "
            f"the robot's sensors: {sensor_list(sensors)}. The reward may read the full "
            "simulator state; φ is what runs on the robot.")


class _Reads:
    """A state's stand-in that notes each field φ reads (``state.data.qpos``,
    ``state.info["push_force"]``), however φ reaches it (``info = state.info`` too)."""

    def __init__(self, state, seen: list):
        self._state, self._seen = state, seen

    @property
    def data(self):
        return _Fields(self._state.data, "state.data.", self._seen)

    @property
    def info(self):
        return _Fields(self._state.info, "state.info", self._seen)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        self._seen.append(f"state.{name}")
        return getattr(self._state, name)


class _Fields:
    def __init__(self, inner, prefix: str, seen: list):
        self._inner, self._prefix, self._seen = inner, prefix, seen

    def _note(self, text: str):
        if text not in self._seen:
            self._seen.append(text)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        self._note(f"{self._prefix}{name}")
        return getattr(self._inner, name)

    def __getitem__(self, key):
        self._note(f'{self._prefix}["{key}"]')
        return self._inner[key]

    def get(self, key, default=None):
        self._note(f'{self._prefix}["{key}"]')
        return self._inner.get(key, default)


def simulator_reads(fn, state) -> list[str]:
    """The simulator fields ``fn`` (a φ) reads from ``state``, in the order it reads them."""
    seen: list[str] = []
    try:
        fn(_Reads(state, seen))
    except Exception:  # what it read before it failed is what we want to know
        pass
    return seen


def sensor_features(task) -> dict:
    """The offline features of robot mode: each sensor as it reads, then the task's own
    features over sensors (``offline["robot_features"]``)."""
    out = {n: (int(_size(s.shape)), f'state.sensors["{n}"]') for n, s in task.sensors.items()}
    return {**out, **task.offline.get("robot_features", {})}


def _size(shape) -> int:
    n = 1
    for d in shape:
        n *= int(d)
    return n


def robot_hints(task) -> dict:
    """The offline hints of robot mode: φ's features from the sensors, R's terms as in sim
    mode, the robot default genome (``offline["robot_default"]``, else every sensor)."""
    offline = dict(task.offline)
    features = sensor_features(task)
    default = dict(offline.get("default", {}))
    default["obs"] = list(offline.get("robot_default") or list(task.sensors))
    for key in ("robot_features", "robot_default"):
        offline.pop(key, None)
    return {**offline, "features": features, "default": default}


ROBOT_DOC = """
## In this run φ runs on the robot (observe mode `robot`)
`get_observation(state)` receives only the robot's sensors, as they read on the robot (with
noise, bias and drift), as `state.sensors[name]` (float32 JAX arrays); `state.data`,
`state.info` and everything else above do not exist for it:
| field | shape | sensor (error model: noise and bias std, drift std per sqrt(s)) |
|---|---|---|
{table}
`compute_reward(state, action, next_state)` still receives the full simulator state above: the
reward may use privileged state, as it runs only in simulation. The critic also sees the
privileged state; the policy that ships sees φ alone.
"""


def check_node_supplied(task) -> None:
    """A sensor that no message carries is one the robot-side node knows itself: the
    action it sent last. So it must have the action's shape."""
    if not task.sensor_messages:
        return
    carried = {n for _, fields in task.sensor_messages.values() for n in fields.values()}
    for name, s in task.sensors.items():
        if name not in carried and tuple(s.shape) != (task.action_dim,):
            raise ValueError(f"task {task.name}: sensor {name!r} is in no SENSOR_MESSAGES "
                             "entry, so the robot-side node must supply it, and the one value "
                             f"it knows is its last action ({task.action_dim},), not "
                             f"{tuple(s.shape)}")


def robot_task(task):
    """``task`` in robot mode (a new Task; ``task`` is unchanged)."""
    if task.observe == "robot":
        return task
    if task.family != "mujoco":  # a gridworld agent senses its whole state
        return dataclasses.replace(task, observe="robot")
    if not task.sensors:
        raise ValueError(f"task {task.name} declares no sensors (SENSORS), so it has no robot "
                         "mode: list what the robot measures (limen/core/sensors.py)")
    if not task.robot_observation:
        raise ValueError(f"task {task.name} has sensors but no robot_observation: the default "
                         "φ of robot mode, over state.sensors")
    check_sensors(task.sensors)
    check_node_supplied(task)
    import jax

    sensors, dt = task.sensors, float(task.constants["CTRL_DT"])
    base_reset, base_step = task.reset, task.step

    dynamics = task.dynamics or (lambda key: {})

    def now(state):  # what the sensors read in ``state``
        return readings(sensors, state, state.sim[SENSOR_STATE_KEY], state.info["step_count"])

    def reset(key):
        state = base_reset(key)
        errors = initial_errors(sensors, jax.random.fold_in(key, SENSOR_KEY_SALT))
        k_dyn, k_lag = jax.random.split(jax.random.fold_in(key, ROBUST_KEY_SALT))
        sim = {**state.sim, SENSOR_STATE_KEY: errors,
               "lag": jax.random.bernoulli(k_lag, LATENCY_P)}
        drawn = dynamics(k_dyn)
        if drawn:
            sim["dynamics"] = drawn
        state = state._replace(sim=sim)
        return state._replace(sim={**sim, "held": now(state)})

    def step(key, state, action):
        held = now(state)  # a lagging episode's φ reads these one step late
        out = base_step(key, state, action)
        s = out.state
        errors = advance_errors(sensors, s.sim[SENSOR_STATE_KEY], s.info["step_count"], dt)
        return out._replace(state=s._replace(
            sim={**s.sim, SENSOR_STATE_KEY: errors, "held": held}))

    def sense(state):
        lag = state.sim["lag"]
        fresh = now(state)
        return Sensed({n: jax.numpy.where(lag, state.sim["held"][n], v)
                       for n, v in fresh.items()})

    return dataclasses.replace(
        task, observe="robot", reset=reset, step=step, sense=sense,
        default_observation=task.robot_observation,
        privileged_observation=task.default_observation,
        state_doc=task.state_doc + ROBOT_DOC.format(table=sensor_table(sensors)),
        offline=robot_hints(task) if task.offline else task.offline)


def add_sensor_errors(task, states, key):
    """Robot-mode states from states that lack the sensor error state (rebuilt from raw
    records, batched along axis 0): each gets an episode's bias drawn, and no drift yet."""
    import jax

    import jax.numpy as jnp

    n = jax.tree.leaves(states.info)[0].shape[0]
    errors = jax.vmap(lambda k: initial_errors(task.sensors, k))(jax.random.split(key, n))
    held = jax.vmap(lambda s, e: readings(task.sensors, s, e, s.info["step_count"]))(
        states, errors)
    return states._replace(sim={**(states.sim or {}), SENSOR_STATE_KEY: errors,
                                "lag": jnp.zeros(n, bool), "held": held})


_ROBOT_TASKS: dict = {}  # id(task) -> (task, its robot mode): one set of functions to jit


def observe_task(task, observe: str):
    """``task`` in observe mode ``observe`` (the robot mode of a task is built once)."""
    check_mode(observe)
    if observe == "sim":
        return task
    if id(task) not in _ROBOT_TASKS:
        _ROBOT_TASKS[id(task)] = (task, robot_task(task))
    return _ROBOT_TASKS[id(task)][1]
