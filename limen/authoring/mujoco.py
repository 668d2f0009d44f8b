"""Build a MuJoCo task from its parts: a model, its control step, and a few hooks.

A task file writes what is its own — the model loader, a :class:`Hooks` subclass (how
an action becomes ctrl, the reset randomisation, the per-step forces and moving
targets, the readings that fill ``state.info``, the failure test and the metric),
the success rule and the texts — and calls :func:`mujoco_task`. The builder provides
the rest: the MJX template and substeps, NaN handling, the native float64 twin
stepping the same hooks, the raw record hooks, the state doc's closing paragraph and,
with :func:`lazy_task`, the module's ``TASK`` built on first use::

    class Hooks(mj.Hooks):
        def control(self, action, prev, xp):
            return ACTION_SCALE * action
        def readings(self, d, now, xp):
            return {"height": d.qpos[2]}
        def metric(self, info, failed, xp):
            return xp.stack([info["height"]])

    def make(max_steps=100):
        return mj.mujoco_task(Hooks(load_model()), name="hop", ctrl_dt=0.02, ...)

    __getattr__ = mj.lazy_task(make)
"""

from __future__ import annotations

import functools
from typing import Callable

from limen.core.task import Task

from .mujoco_assets import (load_model, menagerie_dir, playground_dir, playground_model,
                            require_mujoco)
from .mujoco_hooks import Hooks
from .mujoco_mjx import reset_and_step, with_data_fields
from .mujoco_native import NativeTwin
from .mujoco_score import RawScore
from .mujoco_state import (Data, State, flatten_raw, sensor_slices, state_from_raw,  # noqa: F401
                           with_data, yaw)
from limen.core.sensors import Sensor  # noqa: F401 (task files import it from here too)

# What a task file reaches through ``from limen.authoring import mujoco as mj``.
__all__ = ["DOC_END", "Data", "Hooks", "Sensor", "State", "brax_paper_preset", "brax_training",
           "doc_head", "flatten_raw", "lazy_task", "load_model", "menagerie_dir",
           "mujoco_task", "playground_dir", "playground_model", "require_mujoco",
           "sensor_slices", "state_from_raw", "yaw"]

# Appended to every MuJoCo task's state doc: the rules every interface program follows.
DOC_END = """\
Write `get_observation(state)` -> 1-D float32 array (at most 512 values) and
`compute_reward(state, action, next_state)` -> float32 scalar, with `jax` and `jax.numpy as jnp`
only: no Python `if`/`while` on array values (use `jnp.where`), no numpy, no I/O.
Read only `state.data` and `state.info` (a recorded bag holds the same fields).
"""


def doc_head(robot: str, info: str = "readings") -> str:
    """The state doc's opening lines, up to the field table's header."""
    return (f"## The state your functions receive ({robot}, MuJoCo MJX)\n"
            f"`state.data` (simulator arrays) and `state.info` (pre-computed {info}), JAX arrays:\n"
            "| field | shape | meaning |\n|---|---|---|\n")


def substeps(ctrl_dt: float, sim_dt: float) -> int:
    n = round(ctrl_dt / sim_dt)
    if n < 1 or abs(n * sim_dt - ctrl_dt) > 1e-9:
        raise ValueError(f"ctrl_dt {ctrl_dt} is not a whole number of sim_dt {sim_dt} steps")
    return n


def mujoco_task(hooks: Hooks, *, name: str, description: str, state_doc: str,
                ctrl_dt: float, sim_dt: float, max_steps: int, raw_fields: dict,
                step_success: Callable, success: Callable | None = None,
                episode_error: Callable | None = None, error_name: str = "mean_error",
                score_raw: Callable | None = None, constants: dict | None = None,
                offline: dict | None = None, nested: dict[str, tuple[str, ...]] | None = None,
                keyframe: str | None = "home", **task_fields) -> Task:
    """A continuous-control Task stepping ``hooks`` (built on its MjModel) in MJX.

    ``raw_fields``: name -> shape (or (shape, dtype)) of every ``state.info`` entry
    of a raw record, in order (one of them ``step_count``, which the builder counts);
    the four :class:`Data` fields come first, sized by the model. ``step_success(metric_sum, length,
    last)``: an episode's running success; ``success`` (same arguments) defaults to
    that over all ``max_steps``. ``episode_error(metric_sum, length)``: its distance
    from success, lower is better (default: the episode mean of metric[0]), reported
    as ``error_name`` when a recorded trajectory is scored; ``score_raw(raw,
    max_steps)`` replaces that scoring. ``constants`` gain CTRL_DT and MAX_STEPS, the
    ``offline`` hints the PPO gamma. ``nested``: info entries that are dicts, and the
    key order their raw arrays stack in. ``keyframe``: the start pose (None: qpos0).
    The other Task fields (budget, ppo, presets, ...) pass through.
    """
    model = hooks.model
    model.opt.timestep = sim_dt
    n = substeps(ctrl_dt, sim_dt)
    raw_fields = with_data_fields(model, raw_fields)
    reset, step, mjx_model = reset_and_step(hooks, n_substeps=n, max_steps=max_steps,
                                            raw_fields=raw_fields, keyframe=keyframe)

    def full_length_success(metric_sum, length, last):
        return (length >= max_steps) & step_success(metric_sum, length, last)

    success = success or full_length_success
    episode_error = episode_error or first_metric_mean
    score = (functools.partial(score_raw, max_steps=max_steps) if score_raw else
             RawScore(hooks, success, episode_error, error_name, max_steps,
                      raw_fields, nested))
    info_names = [k for k in raw_fields if k not in Data._fields]

    return Task(
        name=name, description=description, state_doc=state_doc + DOC_END,
        reset=reset, step=step, success=success, step_success=step_success,
        episode_error=episode_error, error_name=error_name,
        num_actions=None, action_dim=int(model.nu), max_steps=max_steps, family="mujoco",
        simulator=(model, mjx_model), raw_fields=raw_fields,
        offline=hints_with_gamma(offline or {}, task_fields.get("ppo", {})),
        constants={"CTRL_DT": ctrl_dt, "MAX_STEPS": max_steps, **(constants or {})},
        state_from_raw=lambda raw: state_from_raw(raw, nested),
        raw_from_state=lambda state: flatten_raw(state, nested),
        score_raw=score, success_from_raw=lambda raw: score(raw)["success"],
        native=lambda: NativeTwin(hooks, n, max_steps, info_names, nested),
        dynamics=lambda key: hooks.dynamics(key, mjx_model),
        **task_fields)


def hints_with_gamma(offline: dict, ppo: dict) -> dict:
    """The offline hints' discount is the task's PPO one unless they name their own."""
    if "gamma" in offline or "gamma" not in ppo:
        return offline
    return {**offline, "gamma": ppo["gamma"]}


def first_metric_mean(metric_sum, length):
    return metric_sum[0] / length


def lazy_task(make: Callable[[], Task]):
    """A module ``__getattr__`` that builds ``TASK`` on first use, so listing tasks needs
    neither MuJoCo nor a model load: ``__getattr__ = lazy_task(make)``."""
    build = functools.cache(make)

    def __getattr__(name):
        if name == "TASK":
            return build()
        raise AttributeError(name)

    return __getattr__


def brax_training(*, lr: float, ent_coef: float, max_grad_norm: float, num_minibatches: int,
                  epochs: int, policy: tuple, value: tuple, **paper) -> dict:
    """A task's ``ppo`` and ``presets`` from the reference's Brax training config: our
    trainer's overrides, and ``--ppo paper`` (:func:`brax_paper_preset`, given the
    config's num_envs, unroll, batch_size and num_evals as ``paper``)."""
    critic = {} if value == policy else {"critic_hidden": value}
    ppo = {"lr": lr, "gamma": 0.97, "gae_lambda": 0.95, "ent_coef": ent_coef,
           "max_grad_norm": max_grad_norm, "update_epochs": epochs,
           "num_minibatches": num_minibatches, "hidden": policy, **critic,
           "activation": "swish", "anneal_lr": False}
    preset = brax_paper_preset(lr=lr, ent_coef=ent_coef, max_grad_norm=max_grad_norm,
                               num_minibatches=num_minibatches, epochs=epochs, policy=policy,
                               value=value, **paper)
    return {"ppo": ppo, "presets": {"paper": preset}}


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
