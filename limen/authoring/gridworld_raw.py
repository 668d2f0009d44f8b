"""The gridworld tasks' raw record: the xminigrid State as flat fields, and back.

The ROS bridge and the bag replays carry these; success is decided by re-checking the
goal with the task's own step.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from limen.core.task import Task


def raw_fields(height: int, width: int) -> dict:
    """The raw state a robot-side φ receives, field -> (shape, dtype) (see ``limen.rosio.bags``)."""
    return {"grid": ((height, width, 2), "uint8"), "position": ((2,), "int32"),
            "direction": ((), "int32"), "pocket": ((2,), "uint8"), "step_num": ((), "int32")}


def raw_from_state(state) -> dict:
    """The raw fields of a (possibly batched) State, as NumPy arrays."""
    return {"grid": np.asarray(state.grid), "position": np.asarray(state.agent.position),
            "direction": np.asarray(state.agent.direction),
            "pocket": np.asarray(state.agent.pocket), "step_num": np.asarray(state.step_num)}


def add_raw_hooks(task: Task, height: int, width: int) -> None:
    """The ROS bridge's hooks: rebuild a State from raw fields, and decide success from
    a recorded trajectory by re-checking the goal with the task's own step."""
    @functools.cache
    def template():
        """A reset state (key, goal and rule encodings, carry), made on first use: an
        eager xminigrid reset costs every process that loads the task about 1.5 s, and
        most (workers, CLI calls) never rebuild a State from raw fields."""
        with jax.ensure_compile_time_eval():  # concrete even if first asked in a trace
            return task.reset(jax.random.key(0))

    def state_from_raw(raw: dict):
        base = template()
        agent = base.agent.replace(
            position=jnp.asarray(raw["position"], jnp.int32).reshape(2),
            direction=jnp.asarray(raw["direction"], jnp.int32).reshape(()),
            pocket=jnp.asarray(raw["pocket"], jnp.uint8).reshape(2))
        return base.replace(grid=jnp.asarray(raw["grid"], jnp.uint8).reshape(height, width, 2),
                            agent=agent,
                            step_num=jnp.asarray(raw["step_num"], jnp.int32).reshape(()))

    @jax.jit
    def _met(grid, position, direction, pocket, step_num, action):
        def one(g, p, d, k, n, a):
            state = state_from_raw({"grid": g, "position": p, "direction": d, "pocket": k,
                                    "step_num": n})
            return task.step(None, state, a).terminated
        return jax.vmap(one)(grid, position, direction, pocket, step_num, action)

    def success_from_raw(raw: dict) -> bool:
        """raw: (T+1, ...) arrays of the fields above (the states acted in, then the
        final one; T rows also work) plus ``action`` (T,), the action taken in each.
        Success: the goal is met by some step's action."""
        n = len(raw["action"])
        fields = [jnp.asarray(raw[k])[:n] for k in ("grid", "position", "direction", "pocket",
                                                      "step_num")]
        return bool(jnp.any(_met(*fields, jnp.asarray(raw["action"]).astype(jnp.int32))))

    task.raw_fields = raw_fields(height, width)
    task.state_from_raw = state_from_raw
    task.success_from_raw = success_from_raw
    task.raw_from_state = raw_from_state
