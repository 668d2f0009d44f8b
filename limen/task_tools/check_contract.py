"""The success contract (``limen.core.task``): what the trainers read from a task to score an
episode, called as they call it.

``step`` returns an ``EnvStep`` whose ``metric`` is a float vector of ``metric_size``
values; the evaluation sums it over an episode and calls, batched with ``jax.vmap``,
``success(metric_sum, length, last) -> bool`` per episode, ``step_success`` (same
arguments) per step where the task has one, and ``episode_error(metric_sum, length) ->
float`` where it has one. The budget's cascade must read a curve the task measures.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

EPISODES = 4  # a small batch of made-up episodes: the contract is about shapes and types


def check_contract(report, task, transitions) -> None:
    _check_actions(report, task)
    metric = _check_step(report, task, transitions)
    if metric is not None:
        for name in ("success", "step_success"):
            _check_rule(report, task, name)
        _check_error(report, task)
    gate = task.budget.gate_error(task)
    report.add("success", "budget", "cascade_metric", "fail" if gate else "ok",
               gate or f"cascade gate reads {task.budget.cascade_metric}")


def _check_actions(report, task) -> None:
    discrete, continuous = task.num_actions is not None, task.action_dim is not None
    if discrete == continuous:
        report.add("success", "actions", "num_actions/action_dim", "fail",
                   "set exactly one: num_actions (discrete) or action_dim (continuous)")


def _one_transition(task, transitions):
    if transitions is not None:
        states, actions, _ = transitions
        return jax.tree.map(lambda x: x[0], states), actions[0]
    state = jax.eval_shape(task.reset, jax.random.key(0))
    if task.discrete:
        return state, jax.ShapeDtypeStruct((), jnp.int32)
    return state, jax.ShapeDtypeStruct((task.action_dim or 1,), jnp.float32)


def _check_step(report, task, transitions):
    """The metric vector's shape from one traced step, or None where the step is wrong."""
    try:
        state, action = _one_transition(task, transitions)
        out = jax.eval_shape(task.step, jax.random.key(0), state, action)
    except Exception as e:
        report.add("success", "step", "EnvStep", "fail", f"tracing step raised "
                   f"{type(e).__name__}: {_first_line(e)}")
        return None
    metric = getattr(out, "metric", None)
    if metric is None or not hasattr(metric, "shape"):
        report.add("success", "step", "EnvStep", "fail",
                   "step must return limen.core.task.EnvStep(state, done, terminated, metric)")
        return None
    if tuple(metric.shape) != (task.metric_size,):
        report.add("success", "metric", "metric_size", "fail",
                   f"EnvStep.metric has shape {tuple(metric.shape)}; metric_size says "
                   f"({task.metric_size},)")
        return None
    report.add("success", "metric", "metric_size", "ok", f"metric {task.metric_size} value(s)")
    for flag in ("done", "terminated"):
        shape = getattr(getattr(out, flag), "shape", None)
        if shape != ():
            report.add("success", "step", flag, "fail", f"EnvStep.{flag} has shape {shape}; "
                       "one bool per step")
    return metric


def _episodes(task):
    """Made-up (metric_sum, length, last): a batch of zero and of full-length episodes."""
    m = task.metric_size
    metric_sum = jnp.concatenate([jnp.zeros((EPISODES // 2, m)), jnp.ones((EPISODES // 2, m))])
    length = jnp.array([1.0, float(task.max_steps)] * (EPISODES // 2))
    return metric_sum, length, metric_sum / jnp.maximum(length[:, None], 1.0)


def _check_rule(report, task, name: str) -> None:
    rule = getattr(task, name, None)
    if rule is None:
        return  # step_success is optional
    if not callable(rule):
        report.add("success", name, name, "fail", f"{name} is {type(rule).__name__}, not callable")
        return
    try:
        out = jax.jit(jax.vmap(rule))(*_episodes(task))
    except Exception as e:
        report.add("success", name, name, "fail", f"vmapped {name}(metric_sum, length, last) "
                   f"raised {type(e).__name__}: {_first_line(e)}")
        return
    if out.shape != (EPISODES,) or out.dtype != jnp.bool_:
        report.add("success", name, name, "fail", f"returns {out.dtype} of shape "
                   f"{out.shape[1:] or '()'} per episode; return one bool (a comparison)")
        return
    report.add("success", name, name, "ok", f"{name}: a bool per episode")


def _check_error(report, task) -> None:
    error = task.episode_error
    if error is None:
        return
    try:
        metric_sum, length, _ = _episodes(task)
        out = jax.jit(jax.vmap(error))(metric_sum, length)
    except Exception as e:
        report.add("success", "episode_error", "episode_error", "fail", "vmapped episode_error"
                   f"(metric_sum, length) raised {type(e).__name__}: {_first_line(e)}")
        return
    if out.shape != (EPISODES,) or not jnp.issubdtype(out.dtype, jnp.floating):
        report.add("success", "episode_error", "episode_error", "fail",
                   f"returns {out.dtype} of shape {out.shape[1:] or '()'} per episode; "
                   "return one float (lower is better)")
        return
    report.add("success", "episode_error", "episode_error", "ok",
               "episode_error: a float per episode")


def _first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else ""
