"""A MuJoCo task's native twin: the same hooks stepped in plain ``mujoco``, float64.

``reset(state)`` takes the JAX task's reset state, so an episode's randomness (push
plan, target trajectory) is the same in both simulators; ``step(action)`` returns the
next raw record and whether the episode is over. No JAX per step: a robot-side
rollout or a test's real states cost seconds where an MJX compile costs minutes.
"""

from __future__ import annotations

import numpy as np

from .mujoco_assets import require_mujoco
from .mujoco_hooks import Hooks, diverged, next_info
from .mujoco_state import Data, State, flatten_raw

LOADED = ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat")  # what a reset copies over


def float64(value):
    """An info value in the twin's precision (ints, such as a step count, stay ints);
    a copy, as sensordata slices are views that the next mj_step overwrites."""
    if isinstance(value, dict):
        return {k: float64(v) for k, v in value.items()}
    value = np.asarray(value)
    return np.array(value, np.float64 if value.dtype.kind == "f" else value.dtype)


class NativeTwin:
    def __init__(self, hooks: Hooks, n_substeps: int, max_steps: int, info_names, nested=None):
        self.mujoco = require_mujoco()[0]
        self.hooks, self.n_substeps, self.max_steps = hooks, n_substeps, max_steps
        self.model = hooks.model
        self.data = self.mujoco.MjData(self.model)
        self.info_names, self.nested = tuple(info_names), nested
        self.info: dict = {}
        self.sim: dict = {}

    def raw(self) -> dict:
        """This step's raw record: the physical arrays, then the task's ``info``."""
        return flatten_raw(State(self._data(), self.info, None), self.nested)

    def reset(self, state: State) -> dict:
        d, src = self.data, state.sim["data"]
        self.mujoco.mj_resetData(self.model, d)
        for name in LOADED:
            getattr(d, name)[:] = np.asarray(getattr(src, name), np.float64)
        self.mujoco.mj_forward(self.model, d)
        # the episode's randomness; not robot mode's sensor errors (a key: JAX draws them)
        self.sim = {k: float64(v) for k, v in state.sim.items() if k not in ("data", "sensors")}
        self.info = self._ordered(state.info)
        return self.raw()

    def step(self, action) -> tuple[dict, bool]:
        """Apply one action; the next raw record and whether the episode is over."""
        action = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        prev = State(self._data(), self.info, self.sim)
        count = self.info["step_count"] + 1
        edits, now = self.hooks.forces(count, prev, np)
        self._edit(edits)
        self.data.ctrl[:] = self.hooks.control(action, prev, np)
        for _ in range(self.n_substeps):
            self.mujoco.mj_step(self.model, self.data)
        edits, later = self.hooks.targets(count, prev, np)
        self._edit(edits)
        now = {**now, **later, "step_count": count}
        self.info = self._ordered(next_info(self.hooks, prev, self.data, now, action, np))
        failed = diverged(self.data, np) | self.hooks.failed(self.info, np)
        return self.raw(), bool(failed or count >= self.max_steps)

    def _ordered(self, info: dict) -> dict:
        """In the twin's precision and the raw record's order (a jitted state's dicts come
        back sorted)."""
        return {k: float64(info[k]) for k in self.info_names}

    def _data(self) -> Data:
        d = self.data
        return Data(d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.actuator_force.copy())

    def _edit(self, edits: dict) -> None:
        for field, (row, value) in edits.items():
            getattr(self.data, field)[row, :len(value)] = value
