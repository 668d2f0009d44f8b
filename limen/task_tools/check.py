"""A task checked before any run: ``check_task("path/to/my_task.py")`` (``limen check-task``).

It loads the task, samples real states as every sandboxed worker does
(``limen.training.evaluate.sample_transitions``), runs the default φ and R through the
checks every candidate gets (``limen.safety.program``), renders and checks every feature
and reward term of the offline hints on those states (``check_hints``), and calls the
success contract as the trainers do (``check_contract``) and on the success path
(``check_success``). A broken hint or contract is a
finding in the returned :class:`TaskReport`, never an exception: only a task that cannot
be loaded at all raises (:class:`TaskLoadError`).
"""

from __future__ import annotations

import time

from limen.task_tools.check_contract import check_contract
from limen.task_tools.check_hints import check_hints
from limen.task_tools.check_programs import checked
from limen.task_tools.check_report import TaskReport, format_report
from limen.task_tools.check_success import check_success_path
from limen.core.interface import Interface

# What a task object must have before anything can be checked (limen.core.task.Task).
REQUIRED = ("name", "state_doc", "default_observation", "default_reward", "reset", "step",
            "success", "num_actions", "action_dim", "max_steps", "budget", "metric_size",
            "constants", "offline", "family")


class TaskLoadError(Exception):
    """The file or name gives no task to check (missing, raises on import, no TASK)."""


def load(name: str):
    from limen.core.task import load_task

    try:
        task = load_task(name)
    except Exception as e:  # a task file may raise anything while it imports
        raise TaskLoadError(f"cannot load task {name}: {type(e).__name__}: {e}") from e
    missing = [a for a in REQUIRED if not hasattr(task, a)]
    if missing:
        raise TaskLoadError(f"{name}: TASK lacks {', '.join(missing)} (build it with "
                            "limen.core.task.Task)")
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
    check_success_path(report, task, transitions)
    check_robot(report, task, transitions)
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


def check_robot(report, task, transitions) -> None:
    """Robot mode (limen/core/mode.py), where the task declares sensors: the contract and
    its messages, the robot default φ and every sensor feature of the hints, checked on
    the sampled states with an episode's sensor errors drawn onto them."""
    if not task.sensors:
        if task.family == "mujoco":
            report.add("robot", "sensors", "SENSORS", "note", "no SENSORS: no robot mode "
                       "(--observe robot); see limen/core/sensors.py")
        return
    import jax

    from limen.core.mode import add_sensor_errors, robot_task
    from limen.rosio.robot_bags import sensor_messages

    try:
        robot = robot_task(task)
        if task.sensor_messages:
            sensor_messages(robot)
    except ValueError as e:
        report.add("robot", "sensors", "SENSORS", "fail", str(e))
        return
    if transitions is None:
        report.add("robot", "sensors", "SENSORS", "skip", "no sampled states")
        return
    key = jax.random.key(0)
    states, actions, nxt = transitions
    sensed = (add_sensor_errors(robot, states, key), actions, add_sensor_errors(robot, nxt, key))
    program, why = checked(Interface(robot.default_observation, robot.default_reward), robot,
                           sensed)
    report.add("robot", "robot_observation", "robot_observation", "ok" if program else "fail",
               why or f"the robot default φ: {program.obs_dim} values from "
                      f"{len(robot.sensors)} sensors")
    from limen.mutators.offline import LIBRARIES
    library = LIBRARIES.get(task.family)
    if library is None or not robot.offline:
        return
    from limen.task_tools.check_programs import ZERO_REWARD, checked_many
    names = list(library.feature_names(robot.offline))
    probes, failures = [], []  # per feature: the interface to check, or why it has none
    for name in names:
        try:
            source = library.render({"obs": [name], "reward": {}}, robot.offline)
            probes.append(Interface(source, ZERO_REWARD))
            failures.append(None)
        except Exception as e:
            probes.append(None)
            failures.append(f"rendering failed: {e}")
    results = checked_many(probes, robot, sensed)
    for name, failure, (program, why) in zip(names, failures, results):
        report.add("robot", name, "robot_features", "ok" if program else "fail",
                   failure or why or "a sensor feature")
    check_port_table(report, task, robot)


def check_port_table(report, task, robot) -> None:
    """``offline["robot_port"]`` (--seed-from, limen/mutators/port.py): each sim feature's
    robot reading must be a robot-mode feature; a sim feature it leaves out is dropped."""
    table = task.offline.get("robot_port")
    if table is None:
        report.add("robot", "robot_port", "robot_port", "note", "no robot_port table: a "
                   "sim-mode run's genomes cannot seed a robot-mode run (--seed-from)")
        return
    from limen.mutators.port import unknown_targets
    unknown = unknown_targets(table, robot.offline["features"])
    silent = [f for f in task.offline.get("features", {}) if f not in table]
    if unknown:
        report.add("robot", "robot_port", "robot_port", "fail",
                   f"names {unknown}, which are no robot-mode feature (a sensor or "
                   "robot_features)")
    else:
        dropped = [f for f, v in table.items() if v is None] + silent
        report.add("robot", "robot_port", "robot_port", "ok" if not silent else "note",
                   f"{len(table) - len(dropped) + len(silent)} sim features read on the robot; "
                   f"dropped when ported: {', '.join(dropped) or 'none'}"
                   + (f" ({', '.join(silent)} not in the table)" if silent else ""))


__all__ = ["TaskLoadError", "TaskReport", "check_task", "format_report", "load"]
