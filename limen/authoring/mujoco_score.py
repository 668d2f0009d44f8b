"""A recorded MuJoCo trajectory scored as the trainer scores an episode.

The hooks replay the recorded info (NumPy): each step's failure test and metric,
summed until the episode ends (a failure, as in training, ends it), then the task's
success rule and episode error. Robot-side rollouts and bag replays use it.
"""

from __future__ import annotations

import numpy as np

from .mujoco_hooks import Hooks, diverged
from .mujoco_state import state_from_raw


class RawScore:
    """``score(raw) -> {"success", error_name, "steps", "survived"}``, where ``raw[k]`` is
    (T+1, ...): the states 0..T of one episode. Only the task's raw fields are read: a
    recording may carry more (``limen score`` adds the T actions)."""

    def __init__(self, hooks: Hooks, success, episode_error, error_name: str,
                 max_steps: int, fields, nested=None):
        self.hooks, self.success, self.episode_error = hooks, success, episode_error
        self.error_name, self.max_steps, self.nested = error_name, max_steps, nested
        self.fields = list(fields)

    def __call__(self, raw: dict) -> dict:
        raw = {k: np.asarray(raw[k]) for k in self.fields}
        total, last, steps, failed = 0.0, None, 0, False
        for t in range(1, len(raw["qpos"])):
            state = state_from_raw({k: v[t] for k, v in raw.items()}, self.nested)
            now = np.bool_(diverged(state.data, np) | self.hooks.failed(state.info, np))
            last = np.asarray(self.hooks.metric(state.info, now, np), np.float64)
            total, steps, failed = total + last, steps + 1, bool(now)
            if failed:
                break
        if not steps:
            return {"success": False, self.error_name: float("inf"), "steps": 0,
                    "survived": False}
        return {"success": bool(self.success(total, steps, last)),
                self.error_name: float(self.episode_error(total, steps)), "steps": steps,
                "survived": steps >= self.max_steps and not failed}
