"""What a task is, and how tasks are found.

A task is a module under ``tasks/`` (or any .py file) that defines ``TASK``, an
object with the attributes of :class:`Task`. The core never imports a task by
name: adding a task is adding a file. ``tasks/`` installs as the package
``limen_tasks`` (a task file imports another as ``from limen_tasks.gridworld_easy
import TASK``); a checkout run without installing gets the same name (:func:`task_package`).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple


# The eval curves both trainers measure; eval_error only for tasks with an episode_error.
CASCADE_METRICS = ("eval_success", "eval_length", "eval_error")
LOWER_IS_BETTER = ("eval_error",)  # a gate on these passes at or below its threshold


def cascade_metric_error(metric: str, name: str = "cascade_metric", task=None) -> str | None:
    """Why ``metric`` cannot be the cascade's curve (of ``task``, where given), or None."""
    if metric not in CASCADE_METRICS:
        return f"{name} {metric!r}: one of {', '.join(CASCADE_METRICS)}"
    if metric == "eval_error" and task is not None and task.episode_error is None:
        return f"{name} 'eval_error': task {task.name} defines no episode_error"
    return None


def gate_passes(value: float, metric: str, threshold: float) -> bool:
    """Whether a cascade checkpoint's seed mean of ``metric`` lets the candidate go on."""
    return value <= threshold if metric in LOWER_IS_BETTER else value >= threshold


class Budget(NamedTuple):
    """Training budget of one candidate. Steps are environment steps per seed."""

    cascade_steps: int
    full_steps: int
    cascade_threshold: float
    seeds: int = 3
    num_envs: int = 1024
    num_steps: int = 16  # rollout length per PPO update
    eval_episodes: int = 128  # per seed, measured after every chunk
    chunks: int = 8  # learning-curve points over the full budget
    # which eval curve the cascade gate compares with cascade_threshold (seed mean):
    # success, or one that rises earlier, such as episode length where surviving wins
    cascade_metric: str = "eval_success"

    def gate_error(self, task=None) -> str | None:
        """Why this budget's cascade cannot be read (on ``task``, where given), or None."""
        return cascade_metric_error(self.cascade_metric, task=task)

    def longer(self, factor: float) -> "Budget":
        """The same run ``factor`` times as long: checkpoints as dense, no cascade cut."""
        return self._replace(full_steps=round(self.full_steps * factor),
                             chunks=max(1, round(self.chunks * factor)), cascade_threshold=0.0)


class EnvStep(NamedTuple):
    state: Any  # the simulator state after the action (before any reset)
    done: Any  # episode over (goal, failure or time limit)
    terminated: Any  # over for a reason other than the time limit
    metric: Any  # float vector, summed over the episode for the success test


@dataclass
class Task:
    """Everything the core needs to know about a task.

    ``reset(key) -> state`` and ``step(key, state, action) -> EnvStep`` are pure
    JAX functions. ``success(metric_sum, length, last) -> bool`` decides one
    episode from the summed per-step metric, its length and the last step's
    metric: a trajectory-level binary outcome, never the evolved reward.
    """

    name: str
    description: str
    state_doc: str
    default_observation: str
    default_reward: str
    reset: Callable
    step: Callable
    success: Callable
    num_actions: int | None  # discrete actions, or None for continuous
    action_dim: int | None  # continuous action size, or None for discrete
    max_steps: int
    budget: Budget
    metric_size: int = 1
    constants: dict = field(default_factory=dict)  # names visible to programs
    offline: dict = field(default_factory=dict)  # hints for the offline mutator
    family: str = ""  # which offline feature library applies
    simulator: Any = None  # the underlying environment, e.g. (env, params), for tests and benches
    ppo: dict = field(default_factory=dict)  # the task's PPOConfig overrides (network, lr, ...)
    # Named trainer presets (``--ppo NAME``): NAME -> {"ppo": PPOConfig overrides,
    # "budget": Budget overrides}, on top of ``ppo`` and ``budget``.
    presets: dict = field(default_factory=dict)
    # One eval step's running success (same arguments as ``success``), for presets that
    # score the fraction of steps that meet it (PPOConfig.success_rule "step_fraction").
    step_success: Callable | None = None
    # ``(metric_sum, length) -> float``: an episode's distance from success in the task's
    # unit, lower is better (Panda: mean tracking error, m). Trainers then measure the
    # eval_error curve, which moves long before a binary success does.
    episode_error: Callable | None = None
    error_name: str = "error"  # what that distance is called in eval lines and scores
    # Robot-side support (MuJoCo tasks; None for gridworlds). A raw record is a dict of
    # NumPy arrays named as in ``raw_fields`` (name -> shape of one step).
    raw_fields: dict | None = None
    state_from_raw: Callable | None = None  # one step's raw dict -> a state φ and R accept
    raw_from_state: Callable | None = None  # a (JAX) state -> one step's raw dict
    success_from_raw: Callable | None = None  # raw dict of (T+1, ...) arrays -> bool
    score_raw: Callable | None = None  # the same -> {"success": bool, task metrics...}
    native: Callable | None = None  # () -> a plain-MuJoCo simulator (reset(state), step(action))
    # XLA flags for the processes that train this task, put before the user's XLA_FLAGS
    # (which win). Compile-bound tasks trade kernel autotuning for compile time.
    xla_flags: str = ""
    # Sandboxed workers sharing one GPU in ``limen evolve --devices`` (``--workers-per-device``
    # wins): compile-bound tasks keep the GPU busy by compiling several candidates at once.
    workers_per_device: int = 2
    # Robot mode (limen/core/mode.py; MuJoCo tasks): the robot's sensors (name ->
    # limen.core.sensors.Sensor) and the default φ over them (``state.sensors``).
    sensors: dict | None = None
    robot_observation: str | None = None
    # How a robot driver publishes those sensors: message name -> (ROS type, {message field:
    # sensor}) (limen/rosio/sensor_msgs.py); sensors in no message the robot-side node knows.
    sensor_messages: dict | None = None
    # ``success_states(key) -> (state, action)``: a state from which ``action`` succeeds
    # within one step, where check-task checks the success path (task_tools/check_success.py).
    success_states: Callable | None = None
    # Set by robot_task, never by a task file: "robot" where φ reads only the sensors,
    # ``sense(state)`` what φ then receives, and the critic's extra input (the sim default φ).
    observe: str = "sim"
    sense: Callable | None = None
    # ``dynamics(key) -> {mjx.Model field: value}``: an episode's randomised dynamics, which
    # robot mode draws at reset (MuJoCo tasks: limen.authoring.mujoco_hooks.Hooks.dynamics).
    dynamics: Callable | None = None
    privileged_observation: str | None = None

    @property
    def discrete(self) -> bool:
        return self.num_actions is not None


def compile_cache_dir() -> Path:
    """XLA's persistent cache shared by every LIMEN worker of this user (``LIMEN_CACHE``
    or ``$XDG_CACHE_HOME/limen``): the check's state sampler, the default interface and a
    resumed candidate compile once, not once per worker and run."""
    root = os.environ.get("LIMEN_CACHE") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "limen"
    return Path(root) / "xla"


MIN_COMPILE_TIME = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"  # JAX's caching threshold


def worker_env(task: Task | None, env: dict | None = None) -> dict:
    """The environment of a worker that trains ``task``: ``env`` plus the task's XLA flags
    and the shared compile cache, which keeps every graph (each unless the caller or the
    user set it)."""
    env = dict(env or {})
    if task is not None and task.xla_flags:
        user = env.get("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
        env["XLA_FLAGS"] = f"{task.xla_flags} {user}".strip()
    if "JAX_COMPILATION_CACHE_DIR" not in env and "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        env["JAX_COMPILATION_CACHE_DIR"] = str(compile_cache_dir())
        env.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))  # LRU beyond 4 GiB
    # JAX caches only graphs that took over a second to compile: a gridworld's check graphs
    # and state sampler take less, and on a fast CPU or at low optimisation (the tests')
    # a candidate's init and evaluation graphs too, so each process compiled them anew
    # (results/README.md, "Graphs under a second's compile").
    if MIN_COMPILE_TIME not in env and MIN_COMPILE_TIME not in os.environ:
        env[MIN_COMPILE_TIME] = "0"
    return env


# What pyproject.toml installs tasks/ as: a top-level "tasks" would be any project's.
TASK_PACKAGE = "limen_tasks"
_CHECKOUT_TASKS = Path(__file__).resolve().parents[2] / "tasks"


def task_package():
    """The package of task files: the installed one, else (a checkout on PYTHONPATH, as the
    device scripts run it) the checkout's ``tasks/``, imported under the installed name."""
    try:
        return importlib.import_module(TASK_PACKAGE)
    except ModuleNotFoundError as e:
        if e.name != TASK_PACKAGE or not (_CHECKOUT_TASKS / "__init__.py").is_file():
            raise
    return _import_folder(TASK_PACKAGE, _CHECKOUT_TASKS)


def _import_folder(name: str, folder: Path):
    spec = importlib.util.spec_from_file_location(name, folder / "__init__.py",
                                                  submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # registered first, as import does: its modules import it by name
    spec.loader.exec_module(module)
    return module


def _task_modules():
    for info in pkgutil.iter_modules(task_package().__path__):
        if not info.name.startswith("_"):
            yield f"{TASK_PACKAGE}.{info.name}"


def list_tasks() -> dict[str, str]:
    """Task name -> module, for every task file under ``tasks/``."""
    found = {}
    for mod in _task_modules():
        module = importlib.import_module(mod)
        # A module may name its task without building it (MuJoCo tasks load models lazily).
        name = getattr(module, "TASK_NAME", None)
        if name is None:
            task = getattr(module, "TASK", None)
            name = task.name if task is not None else None
        if name is not None:
            found[name] = mod
    return found


_FILE_TASKS: dict[tuple, Task] = {}  # (path, mtime, size) -> the task that file defines


def load_task(name: str, observe: str = "sim") -> Task:
    """A task by its name (``gridworld-easy``) or by a path to its .py file, in observe
    mode ``observe`` (``sim``, or ``robot``: limen/core/mode.py). JAX is left as it is:
    where a process installs its CPU lowerings, see ``limen.training.cpu_linalg``."""
    task = _load_task(name)
    if observe == "sim":
        return task
    from limen.core.mode import observe_task
    return observe_task(task, observe)


def _load_task(name: str) -> Task:
    task_package()  # a task file may import the shipped ones (from limen_tasks... import)
    if name.endswith(".py"):
        path = Path(name)
        if not path.is_file():
            raise ValueError(f"task file not found: {name}")
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
        if key not in _FILE_TASKS:  # once per file version: a worker reuses its states
            spec = importlib.util.spec_from_file_location(f"limen_task_{path.stem}", path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            if not hasattr(module, "TASK"):
                raise ValueError(f"{name} defines no TASK")
            _FILE_TASKS[key] = module.TASK
        return _FILE_TASKS[key]
    guess = f"{TASK_PACKAGE}." + name.replace("-", "_")
    try:
        task = getattr(importlib.import_module(guess), "TASK", None)
        if task is not None and task.name == name:
            return task
    except ModuleNotFoundError as e:
        if e.name != guess:
            raise
    known = list_tasks()
    if name not in known:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(sorted(known))}")
    return importlib.import_module(known[name]).TASK
