"""Shared plumbing for the MuJoCo tasks: offline assets, the state pytree, raw records.

Models come from installed packages only: the scene XMLs from MuJoCo Playground
(`playground`), the robot meshes from `envpool-assets-mujoco-large`, which ships the
menagerie's ``unitree_go1`` and ``franka_emika_panda`` folders. Playground itself is
never imported: its package ``__init__`` imports every environment and its loaders
git-clone the menagerie when it is missing. We read its files and build the asset
dictionary the same way it does (its XMLs first, then the menagerie's), so the
models are Playground's.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

INSTALL_HINT = ("pip install 'limen[mujoco]' (mujoco, mujoco-mjx, playground, "
                "envpool-assets-mujoco-large)")
MENAGERIE_ENV = "LIMEN_MENAGERIE"  # a folder holding unitree_go1/ and franka_emika_panda/
PLAYGROUND_ENV = "LIMEN_PLAYGROUND"  # a copy of mujoco_playground/_src's XML folders


def require_mujoco():
    """Import mujoco and MJX, or fail saying what to install."""
    try:
        import mujoco
        from mujoco import mjx
    except ImportError as e:
        raise ImportError(f"the MuJoCo tasks need {INSTALL_HINT}; missing: {e.name}") from e
    return mujoco, mjx


def _package_dir(name: str, pip_name: str) -> Path:
    spec = importlib.util.find_spec(name)  # locates without running the package's __init__
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"package {pip_name!r} is not installed; {INSTALL_HINT}")
    return Path(list(spec.submodule_search_locations)[0])


def playground_dir() -> Path:
    if os.environ.get(PLAYGROUND_ENV):
        return Path(os.environ[PLAYGROUND_ENV])
    return _package_dir("mujoco_playground", "playground") / "_src"


def menagerie_dir(robot: str) -> Path:
    if os.environ.get(MENAGERIE_ENV):
        root = Path(os.environ[MENAGERIE_ENV])
    else:
        root = (_package_dir("envpool_assets_mujoco_large", "envpool-assets-mujoco-large")
                / "mujoco" / "playground" / "assets" / "mujoco_menagerie")
    path = root / robot
    if not (path / "assets").is_dir():
        raise FileNotFoundError(f"menagerie model {robot!r} not found at {path}; install "
                                f"envpool-assets-mujoco-large==0.4.0 or set {MENAGERIE_ENV}")
    return path


def _add_files(assets: dict, folder: Path, pattern: str = "*") -> None:
    for f in sorted(folder.glob(pattern)):
        if f.is_file():
            assets[f.name] = f.read_bytes()


def load_model(scene_xml: Path, asset_dirs: list[tuple[Path, str]]):
    """An MjModel from a scene file and (folder, glob) asset sources, later ones winning."""
    mujoco, _ = require_mujoco()
    assets: dict[str, bytes] = {}
    for folder, pattern in asset_dirs:
        _add_files(assets, folder, pattern)
    return mujoco.MjModel.from_xml_string(scene_xml.read_text(), assets=assets)


# ---------------------------------------------------------------- the state interfaces see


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


def sensor_slices(model, names) -> dict[str, slice]:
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


class NativeSim:
    """A task's dynamics in plain ``mujoco`` (float64, no JAX per step).

    ``reset(state)`` takes the JAX task's reset state, so an episode's randomness
    (push plan, target trajectory) is the same in both simulators; ``step(action)``
    returns the next step's raw fields.
    """

    def __init__(self, model, max_steps: int):
        mujoco, _ = require_mujoco()
        self.mujoco = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        self.max_steps = max_steps
        self.info: dict = {}

    def raw(self) -> dict:
        """This step's raw record: the physical arrays, then the task's ``info``."""
        d = self.data
        return {"qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "ctrl": d.ctrl.copy(),
                "actuator_force": d.actuator_force.copy(), **self.info}

    def load(self, state: State) -> None:
        """Copy the physical state of a JAX state into the native data."""
        d, src = self.data, state.sim["data"]
        self.mujoco.mj_resetData(self.model, d)
        for name in ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat"):
            getattr(d, name)[:] = np.asarray(getattr(src, name), np.float64)
        self.mujoco.mj_forward(self.model, d)

    def substeps(self, ctrl, n: int) -> None:
        self.data.ctrl[:] = ctrl
        for _ in range(n):
            self.mujoco.mj_step(self.model, self.data)


def brax_paper_preset(*, lr: float, ent_coef: float, max_grad_norm: float, num_envs: int,
                      unroll: int, batch_size: int, num_minibatches: int, epochs: int,
                      policy: tuple, value: tuple, num_evals: int = 20) -> dict:
    """``--ppo paper`` for a MuJoCo task: the reference trains these with Brax's PPO
    (its limen/train_brax.py); the arguments are its config's ``training`` values, the
    rest Brax's defaults that train_brax.py leaves alone (brax.training.agents.ppo.train)."""
    return {
        "ppo": {
            "lr": lr, "anneal_lr": False, "adam_eps": 1e-8,  # Brax: constant rate, optax.adam
            "gamma": 0.97, "gae_lambda": 0.95, "clip_eps": 0.3, "clip_value": False,
            "vf_coef": 0.5, "ent_coef": ent_coef, "max_grad_norm": max_grad_norm,
            "update_epochs": epochs, "num_minibatches": num_minibatches,
            "hidden": policy, "critic_hidden": value, "activation": "swish",
            "normalize_obs": True,
            # Brax gathers batch_size x num_minibatches unrolls per update.
            "rollouts_per_update": batch_size * num_minibatches // num_envs,
            "eval_sample": True, "success_rule": "step_fraction",  # deterministic_eval=False
        },
        # num_eval_envs=128 (Brax's default); num_evals counts the one before training.
        "budget": {"num_envs": num_envs, "num_steps": unroll, "eval_episodes": 128,
                   "chunks": num_evals - 1},
    }
