"""Programs run through the checks every candidate gets, and their values compared."""

from __future__ import annotations

import jax
import numpy as np

from limen.safety.program import (Interface, Rejected, check_interface, observed_on,
                                  run_checks_together, trace_interface)

# The other half of a one-sided probe: a hint's feature is checked with a reward that
# cannot fail, and a term with such an observation, so a finding names one hint only.
ZERO_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    return jnp.zeros(1, jnp.float32)
'''
ZERO_REWARD = '''\
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.float32(0.0)
'''


def checked(interface: Interface, task, transitions):
    """(Checked, None) where every stage passes, else (None, "[stage] why")."""
    try:
        return check_interface(interface, task.constants, lambda: transitions, task.sense,
                               task.sensors), None
    except Rejected as e:
        return None, _why(e)


def _why(e: Rejected) -> str:
    return f"[{e.stage}] {e.message}"


def checked_many(interfaces: list, task, transitions) -> list:
    """:func:`checked` for each interface, their jit and finite stages in one compile; a
    None in ``interfaces`` (nothing to check) gives (None, None)."""
    out = [None] * len(interfaces)
    traced = []  # (index, Checked) of the programs that trace
    for i, interface in enumerate(interfaces):
        if interface is None:
            out[i] = (None, None)
            continue
        try:
            traced.append((i, trace_interface(interface, task.constants, lambda: transitions,
                                              task.sense, task.sensors)))
        except Rejected as e:
            out[i] = (None, _why(e))
    verdicts = run_checks_together([c for _, c in traced], *transitions) if traced else []
    for (i, program), verdict in zip(traced, verdicts):
        if isinstance(verdict, Rejected):
            out[i] = (None, _why(verdict))
        else:
            program.notes += verdict
            out[i] = (program, None)
    return out


def values(program, transitions) -> tuple[np.ndarray, np.ndarray]:
    """φ on every sampled state and R on every sampled transition."""
    states, actions, next_states = transitions
    phi, seen = observed_on(program, states)
    obs = jax.jit(jax.vmap(phi))(seen)
    reward = jax.jit(jax.vmap(program.compute_reward))(states, actions, next_states)
    return np.asarray(obs, np.float64), np.asarray(reward, np.float64)


def difference(ours: np.ndarray, theirs: np.ndarray) -> str | None:
    """Why two arrays of values are not the same values, or None (float32 rounding aside)."""
    if ours.shape != theirs.shape:
        return (f"shape {ours.shape[1:] or '()'} per state, the task's default "
                f"{theirs.shape[1:] or '()'}")
    if np.allclose(ours, theirs, rtol=1e-5, atol=1e-6):
        return None
    gap = np.abs(ours - theirs)
    where = np.unravel_index(np.argmax(gap), gap.shape)
    return (f"values differ: max |diff| {gap.max():.3g} (at state {where[0]}"
            + (f", value {where[1]}" if len(where) > 1 else "") + ")")
