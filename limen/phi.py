"""Robot-side φ: an exported interface applied to raw state, live (``phi`` node) or offline
(``limen score``). Needs the task's ``state_from_raw`` hook (and ``success_from_raw``
to score); a task without them says so instead of guessing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from limen.bags import task_raw_fields


def _hook(task, name: str):
    fn = getattr(task, name, None)
    if fn is None:
        raise NotImplementedError(f"task {task.name} has no {name} hook: it cannot be "
                                  "used from raw ROS state yet")
    return fn


def load_interface(path, task):
    """(observe(raw_step) -> float32 vector, reward(raw, action, raw_next) -> float) of a
    .py exported by a run, checked and loaded the way candidates are."""
    import jax

    from limen.program import OBS_FN, REWARD_FN, Interface, check_static, load_function

    text = Path(path).read_text()
    check_static(Interface.from_text(text))
    observe = load_function(text, "observation", OBS_FN, task.constants)
    reward = load_function(text, "reward", REWARD_FN, task.constants)
    to_state = _hook(task, "state_from_raw")
    obs_j = jax.jit(lambda raw: observe(to_state(raw)))
    rew_j = jax.jit(lambda raw, a, nxt: reward(to_state(raw), a, to_state(nxt)))
    return (lambda raw: np.asarray(obs_j(raw), np.float32).reshape(-1),
            lambda raw, a, nxt: float(rew_j(raw, a, nxt)), obs_j, rew_j)


class FrameAssembler:
    """Collects one message per raw field into a frame; checks each one.

    A frame is emitted when every field has arrived. A message with the wrong number
    of values or a NaN/inf is dropped; a frame whose fields arrived further apart than
    ``max_skew_s`` is dropped as stale. ``counts`` says how many of each were dropped.
    """

    def __init__(self, fields: dict, max_skew_s: float = 0.5):
        self.fields = fields  # name -> (shape, dtype)
        self.max_skew_s = max_skew_s
        self.pending: dict[str, tuple[float, np.ndarray]] = {}
        self.counts = {"frames": 0, "bad_length": 0, "nonfinite": 0, "stale": 0,
                       "superseded": 0, "unknown": 0}

    def add(self, name: str, values, now: float):
        """Returns (frame or None, the reason this message was dropped or None)."""
        if name not in self.fields:
            self.counts["unknown"] += 1
            return None, "unknown"
        shape, dtype = self.fields[name]
        a = np.asarray(values)
        if a.size != math.prod(shape):
            self.counts["bad_length"] += 1
            return None, f"{name}: {a.size} values, expected {math.prod(shape)}"
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            self.counts["nonfinite"] += 1
            return None, f"{name}: NaN or inf"
        if name in self.pending:
            self.counts["superseded"] += 1  # a field's earlier message never made a frame
        self.pending[name] = (now, a.reshape(shape).astype(dtype))
        oldest = min(t for t, _ in self.pending.values())
        if now - oldest > self.max_skew_s:
            stale = [k for k, (t, _) in self.pending.items() if now - t > self.max_skew_s]
            for k in stale:
                del self.pending[k]
            self.counts["stale"] += len(stale)
            return None, f"stale: {', '.join(stale)}"
        if len(self.pending) < len(self.fields):
            return None, None
        frame = {k: v for k, (_, v) in self.pending.items()}
        self.pending.clear()
        self.counts["frames"] += 1
        return frame, None


def score(bag, interface_path, task_name: str | None = None) -> dict:
    """Recompute φ, R and success from a bag's recorded raw state."""
    import jax

    from limen.bags import read_bag
    from limen.task import load_task

    traj = read_bag(bag)
    task = load_task(task_name or traj.meta["task"])
    _, _, obs_j, rew_j = load_interface(interface_path, task)
    names = list(task_raw_fields(task))
    raw = {k: traj.raw[k] for k in names}
    act = traj.action
    T = traj.steps
    # T+1 raw rows: every reward can be recomputed; T rows (older bags): all but the last.
    n = T if len(next(iter(raw.values()))) > T else max(T - 1, 0)
    obs = np.asarray(jax.vmap(obs_j)({k: v[:T] for k, v in raw.items()}), np.float32)
    if n:
        cur = {k: v[:n] for k, v in raw.items()}
        nxt = {k: v[1:n + 1] for k, v in raw.items()}
        rew = np.asarray(jax.vmap(rew_j)(cur, act[:n], nxt), np.float32)
    else:
        rew = np.zeros(0, np.float32)
    success = bool(_hook(task, "success_from_raw")({**raw, "action": act}))
    recorded = traj.meta.get("success") == "true"
    out = {"bag": str(bag), "task": task.name, "candidate": traj.meta.get("candidate"),
           "steps": T, "obs_dim": int(obs.shape[1]),
           "obs_max_abs_diff": float(np.max(np.abs(obs - traj.obs))) if T else 0.0,
           "reward_max_abs_diff": float(np.max(np.abs(rew - traj.reward[:n]))) if n else 0.0,
           "success": success, "recorded_success": recorded,
           "return": float(rew.sum())}
    out["match"] = (success == recorded and out["obs_max_abs_diff"] < 1e-5
                    and out["reward_max_abs_diff"] < 1e-5)
    return out
