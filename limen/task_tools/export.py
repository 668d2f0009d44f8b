"""A task's own default interface as a standalone file: what ``limen export`` writes and
``limen eval --interface default`` (or ``robot-default``) trains."""

from __future__ import annotations

from limen.core.task import load_task
from limen.safety.program import Interface, exported

DEFAULTS = {"default": "sim", "robot-default": "robot"}  # --interface NAME -> observe mode


def default_interface(task_name: str, observe: str = "sim") -> Interface:
    """The task's default φ and R in ``observe`` mode (robot: its sensors-only φ)."""
    task = load_task(task_name, observe)
    return Interface(task.default_observation, task.default_reward)


def default_text(task_name: str, observe: str = "sim") -> str:
    """The default interface as a file that runs unchanged under ``limen eval``, the phi
    node and the ROS bridge (the task constants it reads spelled out)."""
    task = load_task(task_name, observe)
    mode = " in robot mode (φ reads the sensors only)" if observe == "robot" else ""
    header = (f"The default interface of task {task.name}{mode}\n"
              f"Score it: limen eval --task {task_name} --interface THIS_FILE"
              + (" --observe robot" if observe == "robot" else ""))
    return exported(default_interface(task_name, observe), header, task.constants)
