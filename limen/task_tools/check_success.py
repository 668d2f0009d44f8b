"""The success path: does the task's success test ever fire, and do the reward terms
meant for it work where it does?

Random-action rollouts from reset rarely reach success on a hard task (a swing-up never
stands), so the contract and every term that fires near success would only ever be
checked at 0. A task may give ``success_states(key) -> (state, action)``: a state from
which ``action`` succeeds within one step (for a reach, the target pose and a zero
action; see ``limen new-task --kind mujoco``). ``check-task`` then steps each, holds the
one-step success reading to True, and runs every gene-library reward term on those
transitions. Without it, a note says how often the sampled steps succeeded, and a
contract that never fired on them is said loudly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

PATHS = 8  # success states built per check (one per key)


def one_step_success(task):
    """The task's success reading of one step's metric: ``step_success`` where it has one
    (the running test), else ``success`` read as an episode of that one step."""
    rule = task.step_success if task.step_success is not None else task.success
    return jax.jit(jax.vmap(lambda m: rule(m, jnp.float32(1.0), m)))


def step_metrics(task, states, actions):
    keys = jax.random.split(jax.random.key(1), actions.shape[0])
    out = jax.jit(jax.vmap(task.step))(keys, states, actions)
    return out.state, out.metric


def check_success_path(report, task, transitions) -> None:
    if transitions is None:
        report.add("success", "success path", "success_states", "skip", "no sampled states")
        return
    try:
        states, actions, _ = transitions
        _, metric = step_metrics(task, states, actions)
        fired = int(jnp.sum(one_step_success(task)(metric)))
    except Exception as e:
        report.add("success", "success path", "sampled", "fail",
                   f"reading success on the sampled steps raised {type(e).__name__}: {e}")
        return
    builder = getattr(task, "success_states", None)
    if builder is None:
        if fired:
            report.add("success", "success path", "sampled", "ok",
                       f"success fired on {fired} of {actions.shape[0]} random-action steps")
        else:
            report.add("success", "success path", "success_states", "note",
                       f"success never fired on the {actions.shape[0]} random-action steps, "
                       "so it and the terms near it are checked only where it is false: give "
                       "the task success_states(key) -> (state, action) to check that path")
        return
    path = _success_transitions(report, task, builder)
    if path is not None:
        _check_terms_on(report, task, path)


def _success_transitions(report, task, builder):
    """(states, actions, next_states) from the task's success states, or None with the
    finding that says what is wrong with them."""
    try:
        states, actions = jax.jit(jax.vmap(builder))(jax.random.split(jax.random.key(2), PATHS))
        nxt, metric = step_metrics(task, states, actions)
        fired = one_step_success(task)(metric)
    except Exception as e:
        report.add("success", "success path", "success_states", "fail",
                   f"success_states(key) -> (state, action), stepped once, raised "
                   f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e) else ''}")
        return None
    n = int(jnp.sum(fired))
    if n < PATHS:
        report.add("success", "success path", "success_states", "fail",
                   f"success held after {n} of {PATHS} steps from success_states: the success "
                   "test (or those states) is wrong: it should hold on all of them")
        return None
    report.add("success", "success path", "success_states", "ok",
               f"success holds one step from each of {PATHS} success states")
    return states, actions, nxt


def _check_terms_on(report, task, path) -> None:
    """Each reward term of the gene library, traced and run on the success transitions."""
    if not task.offline:
        return
    from limen.mutators.offline import LIBRARIES
    from limen.core.interface import Interface
    from limen.task_tools.check_hints import _term_plan
    from limen.task_tools.check_programs import ZERO_OBSERVATION, checked_many

    library = LIBRARIES.get(task.family)
    try:
        terms = dict(library.reward_terms(task.offline))
    except Exception as e:  # the hints' own checks (the "terms" section) say what is wrong
        report.add("success", "success path", "terms", "skip", f"{type(e).__name__}: {e}")
        return
    plans = {name: _term_plan(library, task.offline, name, w)[2] for name, w in terms.items()}
    plans = {name: src for name, src in plans.items() if src is not None}  # else: "terms" says
    results = checked_many([Interface(ZERO_OBSERVATION, src) for src in plans.values()], task,
                           path)
    fires = []
    for name, (program, why) in zip(plans, results):
        if program is None:
            report.add("success", name, "on the success path", "fail", why)
            continue
        value = jax.jit(jax.vmap(program.compute_reward))(*path)
        if not bool(jnp.all(jnp.isfinite(value))):
            report.add("success", name, "on the success path", "fail", "not finite there")
        elif bool(jnp.any(value != 0)):
            fires.append(name)
    report.add("success", "success path", "terms", "ok" if fires else "note",
               f"non-zero on the success path: {', '.join(fires)}" if fires else
               "no reward term is non-zero on the success path")
