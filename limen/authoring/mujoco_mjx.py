"""A MuJoCo task's reset and step in MJX, from its hooks (pure JAX, jit- and vmap-able).

The episode's start is the model's keyframe after ``mj_forward``, put on the device
once (the template); reset adds the episode's randomness, step runs the hooks around
``n_substeps`` physics steps in a ``fori_loop``. A NaN (or inf) ends the episode as a
failure.
"""

from __future__ import annotations

from limen.core.task import EnvStep

from .mujoco_assets import require_mujoco
from .mujoco_hooks import Hooks, all_readings, diverged, next_info
from .mujoco_state import Data, State, data_view


def template(model, keyframe: str | None):
    """The keyframe's mjx.Data (qpos and ctrl set; None: qpos0), kinematics computed, on
    the device."""
    import jax
    import jax.numpy as jnp

    mujoco, mjx = require_mujoco()
    d0 = mujoco.MjData(model)
    if keyframe is not None:
        key = model.keyframe(keyframe)
        d0.qpos[:], d0.ctrl[:] = key.qpos, key.ctrl
    mujoco.mj_forward(model, d0)
    return jax.tree.map(jnp.asarray, mjx.put_data(model, d0, impl="jax"))


def edit(d, edits: dict):
    """``d`` with each ``field: (row, value)`` written into ``field[row, :len(value)]``."""
    for field, (row, value) in edits.items():
        array = getattr(d, field)
        d = d.replace(**{field: array.at[row, :value.shape[-1]].set(value)})
    return d


def reset_and_step(hooks: Hooks, *, n_substeps: int, max_steps: int, raw_fields: dict,
                   keyframe: str | None = "home"):
    """The task's ``reset(key)`` and ``step(key, state, action)``."""
    import jax
    import jax.numpy as jnp

    mjx = require_mujoco()[1]
    mjx_model = mjx.put_model(hooks.model, impl="jax")
    start = template(hooks.model, keyframe)
    zeros = initial_info(raw_fields)

    def reset(key):
        d, sim, drawn = hooks.randomise(key, start)
        prev = State(data_view(d), {**zeros, **drawn}, {"data": d, **sim})
        edits, now = hooks.targets(prev.info["step_count"], prev, jnp)
        d = edit(d, edits)
        info = known({**prev.info, **now, **all_readings(hooks, d, now, jnp)}, zeros)
        info = {k: info[k] for k in zeros}  # the raw record's order
        return State(data_view(d), info, {**prev.sim, "data": d})

    def step(key, state, action):
        del key  # the episode's randomness was drawn at reset
        action = jnp.clip(action, -1.0, 1.0)
        d = state.sim["data"]
        prev = State(data_view(d), state.info, state.sim)
        count = state.info["step_count"] + 1
        edits, now = hooks.forces(count, prev, jnp)
        d = edit(d, edits).replace(ctrl=hooks.control(action, prev, jnp))
        # robot mode's episode dynamics (limen/core/mode.py): model fields drawn at reset
        m = mjx_model.replace(**state.sim["dynamics"]) if "dynamics" in state.sim else mjx_model
        d = jax.lax.fori_loop(0, n_substeps, lambda _, x: mjx.step(m, x), d)
        edits, later = hooks.targets(count, prev, jnp)
        d = edit(d, edits)
        now = {**now, **later, "step_count": count}
        info = known(next_info(hooks, prev, d, now, action, jnp), zeros)
        failed = diverged(d, jnp) | hooks.failed(info, jnp)
        nxt = State(data_view(d), info, {**state.sim, "data": d})
        done = failed | (count >= max_steps)
        return EnvStep(nxt, done, failed, hooks.metric(info, failed, jnp))

    return reset, step, mjx_model


def known(info: dict, declared: dict) -> dict:
    """``info``, once every entry the hooks made is one the raw record declares (checked
    while tracing: a stray entry would change the state's shape between steps)."""
    stray = sorted(set(info) - set(declared))
    if stray:
        raise ValueError(f"info entries {stray} are not in raw_fields")
    return info


def initial_info(raw_fields: dict) -> dict:
    """Zeros for every info entry of the raw record, in its dtype, before reset fills
    in the randomised entries and the readings."""
    import jax.numpy as jnp

    out = {}
    for name, spec in raw_fields.items():
        if name in Data._fields:
            continue
        typed = len(spec) == 2 and isinstance(spec[0], tuple)  # (shape, dtype), as bags reads it
        shape, dtype = spec if typed else (spec, "float32")
        out[name] = jnp.zeros(shape, dtype)
    return out


def with_data_fields(model, raw_fields: dict) -> dict:
    """The raw record's fields: the simulator's (sized by the model), then the info's.
    Simulator fields the task lists must have the model's sizes."""
    sizes = {"qpos": model.nq, "qvel": model.nv, "ctrl": model.nu, "actuator_force": model.nu}
    for name, size in sizes.items():
        if name in raw_fields and tuple(raw_fields[name]) != (size,):
            raise ValueError(f"raw_fields[{name!r}] must be ({size},) for this model")
    return {**{name: (int(size),) for name, size in sizes.items()}, **raw_fields}
