"""The state a MuJoCo task's φ and R see, and its raw record (the robot's wire format).

A raw record is one step's dict of NumPy arrays: the :class:`Data` fields, then the
``info`` entries; an info entry that is a dict (``nested``) travels as one stacked array.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class Data(NamedTuple):
    """The simulator fields interfaces may read (``state.data.qpos`` ...), as recorded."""

    qpos: Any
    qvel: Any
    ctrl: Any
    actuator_force: Any


class State(NamedTuple):
    """What φ and R receive: ``state.data`` and ``state.info`` with the paper's names.

    ``sim`` holds ``{"data": mjx.Data, ...}`` plus the episode's pre-drawn randomness;
    it exists only in simulation, so interfaces must not read it (None robot-side).
    """

    data: Data
    info: dict
    sim: Any


def data_view(d) -> Data:
    return Data(d.qpos, d.qvel, d.ctrl, d.actuator_force)


def with_data(state: State, **fields) -> State:
    """``state`` with MJX data fields replaced (``qpos=..., qvel=...``), the view φ and R
    read following: a state built by hand, as a task's ``success_states`` builds one."""
    d = state.sim["data"].replace(**fields)
    return State(data_view(d), state.info, {**state.sim, "data": d})


def sensor_slices(model, names) -> dict[str, slice]:
    """Where each named sensor's values sit in ``sensordata``."""
    out = {}
    for name in names:
        s = model.sensor(name)
        out[name] = slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))
    return out


def yaw(quat, xp):
    """Heading of a [w, x, y, z] quaternion (xp: numpy or jax.numpy)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    return xp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def flatten_raw(state: State, nested: dict[str, tuple[str, ...]] | None = None) -> dict:
    """One step's raw fields (name -> np.ndarray) from a state: data fields plus info.

    ``nested`` names info entries that are dicts and the key order they flatten in.
    """
    raw = {k: np.asarray(v) for k, v in state.data._asdict().items()}
    for k, v in state.info.items():
        if nested and k in nested:
            raw[k] = np.stack([np.asarray(v[n]) for n in nested[k]], -1)
        else:
            raw[k] = np.asarray(v)
    return raw


def state_from_raw(raw: dict, nested: dict[str, tuple[str, ...]] | None = None) -> State:
    """The inverse of :func:`flatten_raw`, for one step (``sim`` is None). Arrays pass
    through as they are, NumPy or JAX, so it also works under ``jax.jit``/``vmap``."""
    arr = lambda v: v if hasattr(v, "shape") else np.asarray(v)  # noqa: E731
    data = Data(*(arr(raw[k]) for k in Data._fields))
    info = {}
    for k, v in raw.items():
        if k in Data._fields:
            continue
        if nested and k in nested:
            info[k] = {n: arr(v)[..., i] for i, n in enumerate(nested[k])}
        else:
            info[k] = arr(v)
    return State(data, info, None)
