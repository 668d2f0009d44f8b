"""A robot's sensors, as a task file declares them: what each measures and how badly.

A MuJoCo task lists the sensors its robot has (``SENSORS`` beside its hooks)::

    SENSORS = {
        "joint_pos": Sensor((12,), lambda s, xp: s.data.qpos[7:], noise=0.017,
                            doc="joint encoders (rad)"),
        "odom_xy": Sensor((2,), lambda s, xp: s.info["pos_xy"], noise=0.01, drift=0.005,
                          doc="leg-odometry position (m)"),
    }

``read(state, xp)`` is the true value, from the simulator's full state (``state.data``,
``state.info``; xp is numpy or jax.numpy). The sensor model adds, per value:
``bias`` (a Gaussian std, drawn once per episode: a calibration offset), ``drift``
(a random walk, std per square-root second: what an estimator integrates up, odometry
position and heading) and ``noise`` (Gaussian white noise, std, drawn afresh each control
step). All draws come from the episode's key, so an episode's readings are reproducible.

In robot mode (``--observe robot``, :mod:`limen.core.mode`) φ receives only these
readings, as ``state.sensors[name]``; the reward and the success metric still read the
full simulator state.
"""

from __future__ import annotations

from typing import Callable, NamedTuple


class Sensor(NamedTuple):
    """One sensor: its shape, the true value it measures and its error model."""

    shape: tuple
    read: Callable  # (state, xp) -> the true value, of ``shape``
    noise: float = 0.0  # white noise std, each step
    bias: float = 0.0  # offset std, drawn per episode
    drift: float = 0.0  # random-walk std per sqrt(second)
    doc: str = ""  # what it is, in the unit it reads, for the state doc and the prompt

    def model(self) -> str:
        """The error model in words, for docs and tables."""
        parts = [f"{name} {value:g}" for name, value in
                 (("noise", self.noise), ("bias", self.bias), ("drift/sqrt(s)", self.drift))
                 if value]
        return ", ".join(parts) if parts else "exact"


SENSOR_STATE_KEY = "sensors"  # where the error state lives in ``state.sim``


def check_sensors(sensors: dict) -> None:
    """Clear errors for a malformed ``SENSORS`` table."""
    if not isinstance(sensors, dict) or not sensors:
        raise ValueError("SENSORS must be a non-empty dict of name -> Sensor")
    for name, s in sensors.items():
        if not isinstance(s, Sensor):
            raise ValueError(f"sensor {name!r} is a {type(s).__name__}, not a Sensor")
        if not name.isidentifier():
            raise ValueError(f"sensor name {name!r} must be an identifier")
        if any(v < 0 for v in (s.noise, s.bias, s.drift)):
            raise ValueError(f"sensor {name!r}: noise, bias and drift are stds, >= 0")


def _normal(key, name: str, shape):
    import zlib

    import jax

    # one stream per sensor, independent of the order the table lists them in
    salt = zlib.crc32(name.encode()) & 0x7FFFFFFF
    return jax.random.normal(jax.random.fold_in(key, salt), shape)


def _step_key(key, count, stream: int):
    """The key of control step ``count`` (an int or float step count) in one stream."""
    import jax
    import jax.numpy as jnp

    count = jnp.asarray(count).astype(jnp.uint32)
    return jax.random.fold_in(jax.random.fold_in(key, count), stream)


def initial_errors(sensors: dict, key) -> dict:
    """An episode's sensor error state: its key, each sensor's bias and zero drift."""
    import jax
    import jax.numpy as jnp

    k_bias, k_run = jax.random.split(key)
    return {"key": k_run,
            "bias": {n: s.bias * _normal(k_bias, n, s.shape) for n, s in sensors.items()},
            "drift": {n: jnp.zeros(s.shape, jnp.float32) for n, s in sensors.items()}}


def advance_errors(sensors: dict, errors: dict, count, dt: float) -> dict:
    """The error state after control step ``count``: each drift walks one step on."""
    import math

    key = _step_key(errors["key"], count, 1)
    drift = {n: errors["drift"][n] + s.drift * math.sqrt(dt) * _normal(key, n, s.shape)
             if s.drift else errors["drift"][n] for n, s in sensors.items()}
    return {**errors, "drift": drift}


def error_at(sensors: dict, errors: dict, count) -> dict:
    """name -> each sensor's error at control step ``count``: bias, drift and this step's
    white noise. It does not depend on the state, so the native twin adds the very same
    draws to its float64 truth (limen.jobs.rollout)."""
    key = _step_key(errors["key"], count, 0)
    out = {}
    for n, s in sensors.items():
        e = errors["bias"][n] + errors["drift"][n]
        out[n] = e + s.noise * _normal(key, n, s.shape) if s.noise else e
    return out


def readings(sensors: dict, state, errors: dict, count) -> dict:
    """name -> what each sensor reads in ``state`` (at control step ``count``): the true
    value plus its error (:func:`error_at`), in float32."""
    import jax.numpy as jnp

    err = error_at(sensors, errors, count)
    return {n: jnp.asarray(s.read(state, jnp), jnp.float32).reshape(s.shape) + err[n]
            for n, s in sensors.items()}


class ErrorStream:
    """An episode's sensor errors step by step, as robot mode's reset and step draw them
    (from the reset state's ``sim["sensors"]``), for a simulator that is not JAX."""

    def __init__(self, sensors: dict, errors: dict, dt: float):
        self.errors = errors
        self._advance, self._at = _stream_functions(sensors, dt)

    def at(self, count: int) -> dict:
        """The errors at step ``count`` (call with 0, 1, 2, ... in turn), float64."""
        import numpy as np

        if count > 0:
            self.errors = self._advance(self.errors, count)
        return {n: np.asarray(v, np.float64) for n, v in self._at(self.errors, count).items()}


_STREAMS: dict = {}  # (id(sensors), dt) -> (sensors, advance, at): jitted once per task


def _stream_functions(sensors: dict, dt: float):
    """The jitted error steps for ``sensors``, built once: a transfer rolls out hundreds of
    episodes, and new functions per episode would compile per episode."""
    import jax

    key = (id(sensors), dt)
    if key not in _STREAMS:
        _STREAMS[key] = (sensors, jax.jit(lambda e, c: advance_errors(sensors, e, c, dt)),
                         jax.jit(lambda e, c: error_at(sensors, e, c)))
    return _STREAMS[key][1:]


def true_readings(sensors: dict, state, xp) -> dict:
    """name -> the true value each sensor measures (no error): what a perfect robot reads."""
    return {n: xp.asarray(s.read(state, xp)).reshape(s.shape) for n, s in sensors.items()}


def sensor_table(sensors: dict) -> str:
    """The sensors as the rows of a state doc's table."""
    rows = [f'| `state.sensors["{n}"]` | {s.shape} | {s.doc} ({s.model()}) |'
            for n, s in sensors.items()]
    return "\n".join(rows)
