"""A task checked before any run: ``check_task("path/to/my_task.py")`` (``limen check-task``).

It loads the task, samples real states as every sandboxed worker does
(``limen.training.evaluate.sample_transitions``), runs the default φ and R through the
checks every candidate gets (``limen.safety.program``), renders and checks every feature
and reward term of the offline hints on those states (``check_hints``), and calls the
success contract as the trainers do (``check_contract``). A broken hint or contract is a
finding in the returned :class:`TaskReport`, never an exception: only a task that cannot
be loaded at all raises (:class:`TaskLoadError`).
"""

from __future__ import annotations

import time

from limen.authoring.check_contract import check_contract
from limen.authoring.check_hints import check_hints
from limen.authoring.check_programs import checked
from limen.authoring.check_report import TaskReport, format_report
from limen.safety.program import Interface

# What a task object must have before anything can be checked (limen.task.Task).
REQUIRED = ("name", "state_doc", "default_observation", "default_reward", "reset", "step",
            "success", "num_actions", "action_dim", "max_steps", "budget", "metric_size",
            "constants", "offline", "family")


class TaskLoadError(Exception):
    """The file or name gives no task to check (missing, raises on import, no TASK)."""


def load(name: str):
    from limen.task import load_task

    try:
        task = load_task(name)
    except Exception as e:  # a task file may raise anything while it imports
        raise TaskLoadError(f"cannot load task {name}: {type(e).__name__}: {e}") from e
    missing = [a for a in REQUIRED if not hasattr(task, a)]
    if missing:
        raise TaskLoadError(f"{name}: TASK lacks {', '.join(missing)} (build it with "
                            "limen.task.Task)")
    return task


def check_task(name: str) -> TaskReport:
    """Every check on the task named ``name`` (a task name or a .py path)."""
    t0 = time.perf_counter()
    task = load(name)
    report = TaskReport(task.name, name, task.family)
    transitions = sample_states(report, task)
    default = check_default(report, task, transitions)
    check_hints(report, task, transitions, default)
    check_contract(report, task, transitions)
    report.seconds = time.perf_counter() - t0
    return report


def sample_states(report, task):
    """The states every candidate's check runs on, or None (a finding says why)."""
    from limen.training.evaluate import sample_transitions

    t0 = time.perf_counter()
    try:
        transitions = sample_transitions(task)
    except Exception as e:
        text = str(e).strip().splitlines()
        report.add("states", "reset/step", "rollout", "fail",
                   f"random-action rollouts raised {type(e).__name__}: "
                   f"{text[0] if text else ''}")
        return None
    n = int(transitions[1].shape[0])
    report.add("states", "states", "rollout", "ok",
               f"{n} transitions from random-action rollouts in {time.perf_counter() - t0:.1f} s")
    return transitions


def check_default(report, task, transitions):
    """The default φ and R through every stage a candidate passes; the checked program or None."""
    if transitions is None:
        report.add("default", "default", "interface", "skip", "no sampled states")
        return None
    program, why = checked(Interface(task.default_observation, task.default_reward), task,
                           transitions)
    if program is None:
        report.add("default", "default", "interface", "fail", why)
        return None
    report.add("default", "default", "interface", "ok",
               f"obs {program.obs_dim} values, reward {program.reward_nodes} nodes")
    for note in program.notes:
        report.add("default", "default", "interface", "note", note)
    return program


__all__ = ["TaskLoadError", "TaskReport", "check_task", "format_report", "load"]
