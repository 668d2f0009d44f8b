"""Trained policies on disk, and running them with NumPy alone.

A policy directory holds ``policy.npz`` (the actor's layers, the Gaussian log std and
the observation statistics), ``policy.json`` (sizes, activation, training config) and,
when known, ``interface.py`` (the φ and R it was trained with, task constants spelled
out). :func:`load_policy` needs neither JAX nor the training code, so a robot-side
node can load it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "limen-policy-1"


def save_policy(directory, params, *, obs_dim: int, action_dim: int, config: dict,
                obs_norm=None, interface_source: str | None = None) -> Path:
    """Write one seed's parameters. ``obs_norm`` is (mean, var) or None; ``config`` must
    hold ``activation`` and ``discrete`` and may hold anything else JSON-ready."""
    if "gru" in params:
        raise ValueError("a recurrent (network 'gru', --ppo paper) policy cannot be exported: "
                         "the NumPy runner and the ROS nodes run MLP policies only")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for i, layer in enumerate(params["actor"]):
        arrays[f"actor_{i}_w"] = np.asarray(layer["w"], np.float32)
        arrays[f"actor_{i}_b"] = np.asarray(layer["b"], np.float32)
    if "log_std" in params:
        arrays["log_std"] = np.asarray(params["log_std"], np.float32)
    if obs_norm is not None:
        arrays["obs_mean"] = np.asarray(obs_norm[0], np.float32)
        arrays["obs_var"] = np.asarray(obs_norm[1], np.float32)
    np.savez(d / "policy.npz", **arrays)
    meta = {"format": FORMAT, "obs_dim": int(obs_dim), "action_dim": int(action_dim),
            "layers": len(params["actor"]), "config": config}
    (d / "policy.json").write_text(json.dumps(meta, indent=1, default=str))
    if interface_source is not None:
        (d / "interface.py").write_text(interface_source)
    return d


def _activation(name: str):
    if name == "tanh":
        return np.tanh
    if name == "swish":
        return lambda x: x / (1.0 + np.exp(-x))
    if name == "relu":
        return lambda x: np.maximum(x, 0.0)
    raise ValueError(f"unknown activation {name!r}")


@dataclass
class Policy:
    layers: list  # [(w, b)], float32
    activation: str
    discrete: bool
    obs_dim: int
    action_dim: int
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    log_std: np.ndarray | None = None
    config: dict = field(default_factory=dict)
    interface_source: str | None = None

    def act(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The action for one observation (or a batch): the Gaussian's mean clipped to
        [-1, 1]; for a discrete policy the most likely action, or with ``rng`` one drawn
        from its softmax, as training and evaluation act (an argmax gridworld policy can
        walk in circles where the sampled one succeeds)."""
        x = np.asarray(obs, np.float32)
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation has {x.shape[-1]} values, the policy takes {self.obs_dim}")
        if self.obs_mean is not None:
            x = np.clip((x - self.obs_mean) / np.sqrt(self.obs_var + 1e-8), -10.0, 10.0)
        f = _activation(self.activation)
        for w, b in self.layers[:-1]:
            x = f(x @ w + b)
        w, b = self.layers[-1]
        out = x @ w + b
        if self.discrete:
            if rng is None:
                return np.argmax(out, axis=-1)
            z = out - out.max(axis=-1, keepdims=True)
            p = np.exp(z) / np.exp(z).sum(axis=-1, keepdims=True)
            return (p.cumsum(axis=-1) > rng.random(p.shape[:-1] + (1,))).argmax(axis=-1)
        return np.clip(out, -1.0, 1.0).astype(np.float32)


def load_policy(directory) -> Policy:
    d = Path(directory)
    meta = json.loads((d / "policy.json").read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{d} holds no {FORMAT} policy (format {meta.get('format')!r})")
    with np.load(d / "policy.npz") as z:
        arrays = {k: z[k] for k in z.files}
    layers = [(arrays[f"actor_{i}_w"], arrays[f"actor_{i}_b"]) for i in range(meta["layers"])]
    cfg = meta["config"]
    source = (d / "interface.py").read_text() if (d / "interface.py").is_file() else None
    return Policy(layers=layers, activation=cfg["activation"], discrete=bool(cfg["discrete"]),
                  obs_dim=meta["obs_dim"], action_dim=meta["action_dim"],
                  obs_mean=arrays.get("obs_mean"), obs_var=arrays.get("obs_var"),
                  log_std=arrays.get("log_std"), config=cfg, interface_source=source)
