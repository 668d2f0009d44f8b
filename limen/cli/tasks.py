"""``limen tasks [TASK]``, ``limen check-task TASK``, ``limen new-task NAME`` and ``limen
export TASK``: the commands for the tasks themselves, by name or as a .py file, apart from
the ones that run evolutions."""

from __future__ import annotations

import json
import sys

from limen.cli.common import error


def add_parsers(sub) -> None:
    t = sub.add_parser("tasks", help="list the tasks, or show one (by name or .py file)")
    t.add_argument("task", nargs="?", default=None, metavar="FILE_OR_NAME",
                   help="show this task in full: a task name or a path to a task file")
    t.set_defaults(fn=cmd_tasks)
    c = sub.add_parser("check-task", help="check a task file before a run: default φ/R, "
                                          "offline hints, success contract")
    c.add_argument("task", metavar="FILE_OR_NAME", help="a task name or a path to a task file")
    c.add_argument("--json", action="store_true", help="print the report as one JSON object")
    c.set_defaults(fn=cmd_check_task)
    n = sub.add_parser("new-task", help="write a commented task file to start from (it "
                                        "passes check-task as written)")
    n.add_argument("name", help="the task's name, e.g. my-reach (file: ./my_reach.py)")
    n.add_argument("--kind", choices=["gridworld", "mujoco"], default="gridworld")
    n.add_argument("--model", default=None, metavar="SCENE_XML",
                   help="--kind mujoco: your MJCF scene file (default: an inline example)")
    n.add_argument("--out", default=None, metavar="PATH",
                   help="where to write it (default: ./NAME.py, with - as _)")
    n.set_defaults(fn=cmd_new_task)
    x = sub.add_parser("export", help="write a task's default interface as a standalone file "
                                      "(to read, edit, or evolve from)")
    x.add_argument("task", metavar="FILE_OR_NAME", help="a task name or a path to a task file")
    x.add_argument("--observe", default="sim", choices=("sim", "robot"),
                   help="robot: the default φ over the task's sensors only")
    x.add_argument("--out", default=None, metavar="FILE", help="default: print it")
    x.set_defaults(fn=cmd_export)


def cmd_export(args) -> int:
    from pathlib import Path

    from limen.task_tools.export import default_text

    try:
        text = default_text(args.task, args.observe)
    except (ValueError, ImportError) as e:  # no such task; robot mode on a task without sensors
        return error(str(e))
    if args.out is None:
        print(text, end="")
        return 0
    Path(args.out).write_text(text)
    print(f"wrote {args.out}\nscore it: limen eval --task {args.task} --interface {args.out}"
          + (" --observe robot" if args.observe == "robot" else ""), file=sys.stderr)
    return 0


def cmd_new_task(args) -> int:
    from limen.task_tools.new_task import write_task

    try:
        path = write_task(args.name, args.kind, args.model, args.out)
    except (ValueError, FileExistsError) as e:
        return error(str(e))
    print(f"wrote {path}\nnext: limen check-task {path}\n"
          f"then: limen evolve --task {path} --iterations 10 --out runs/{args.name}")
    return 0


def cmd_check_task(args) -> int:
    """Exit 0 when every check passes, 1 when one fails, 2 when the task does not load."""
    from limen.task_tools.check import TaskLoadError, check_task, format_report

    _share_compile_cache()
    try:
        report = check_task(args.task)
    except TaskLoadError as e:
        return error(str(e))
    if args.json:
        print(json.dumps(report.to_dict()), file=args.json_out, flush=True)
    else:
        print(format_report(report))
    return 0 if report.passed else 1


def _share_compile_cache() -> None:
    """Compile into the workers' cache (``limen.core.task.worker_env``), as they would: checking
    the task again after an edit, and the run after that, reuse the state sampler's
    compile (minutes for an MJX task on a CPU). A cache of the user's own wins."""
    import os

    import jax

    from limen.core.task import MIN_COMPILE_TIME, worker_env

    env = worker_env(None, {})
    if MIN_COMPILE_TIME in env:  # not the user's own (JAX read that at import)
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(env[MIN_COMPILE_TIME]))
    if "JAX_COMPILATION_CACHE_DIR" in os.environ:
        return  # JAX read it at import
    jax.config.update("jax_compilation_cache_dir", env["JAX_COMPILATION_CACHE_DIR"])
    if "JAX_COMPILATION_CACHE_MAX_SIZE" not in os.environ:
        jax.config.update("jax_compilation_cache_max_size",
                          int(env["JAX_COMPILATION_CACHE_MAX_SIZE"]))


def cmd_tasks(args) -> int:
    from limen.core.task import list_tasks, load_task

    if args.task is not None:
        return _show_task(args.task)
    for name in sorted(list_tasks()):
        try:
            t = load_task(name)
        except ImportError as e:  # an optional extra (e.g. mujoco) is not installed
            print(f"{name:20s} unavailable: {e}")
            continue
        print(f"{name:20s} {t.description.splitlines()[0]}\n{'':20s} {_budget_line(t.budget)}")
    return 0


def _budget_line(b) -> str:
    return (f"budget: cascade {b.cascade_steps:,} / full {b.full_steps:,} steps x {b.seeds} "
            f"seeds, threshold {b.cascade_metric} {b.cascade_threshold}")


def _show_task(name: str) -> int:
    from limen.core.task import load_task

    try:
        t = load_task(name)
    except Exception as e:  # a task file may raise anything while it imports
        return error(f"cannot load task {name}: {type(e).__name__}: {e}")
    for line in _task_lines(t):
        print(line)
    print(f"check it before a run: limen check-task {name}")
    return 0


def _task_lines(t) -> list[str]:
    b = t.budget
    actions = (f"{t.num_actions} discrete actions" if t.num_actions is not None
               else f"{t.action_dim} continuous actions")
    extras = [n for n in ("step_success", "episode_error") if getattr(t, n, None) is not None]
    return [
        f"{t.name}: {t.description.splitlines()[0]}",
        f"  family {t.family or '-'}; {actions}; {t.max_steps} steps; metric "
        f"{t.metric_size} value(s); success contract: success"
        + "".join(f", {n}" for n in extras),
        f"  {_budget_line(b)}",
        f"          {b.num_envs} envs x {b.num_steps} steps per update, {b.eval_episodes} eval "
        f"episodes, {b.chunks} chunks",
        *[f"          note: {n}" for n in _rounding(t)],
        f"  trainer: {_ppo_line(t)}; presets: {', '.join(sorted(t.presets)) or 'none'}",
        f"  offline hints: {_hints_line(t)}",
        f"  workers per GPU {t.workers_per_device}; XLA flags: {t.xla_flags or 'none'}",
        f"  constants for programs: {', '.join(sorted(t.constants)) or 'none'}",
        *_sensor_lines(t),
    ]


def _sensor_lines(t) -> list[str]:
    """Robot mode, where the task has it: each sensor, its error model and message."""
    sensors = getattr(t, "sensors", None)
    if not sensors:
        return ["  robot mode: none (the task defines no sensors)"]
    carried = {sensor: f"{msg} ({ros_type} .{key})"
               for msg, (ros_type, fields) in (getattr(t, "sensor_messages", None) or {}).items()
               for key, sensor in fields.items()}
    lines = [f"  robot mode (--observe robot): φ reads {len(sensors)} sensors, as state.sensors"]
    for name, s in sensors.items():
        where = carried.get(name, "no message: the robot-side node supplies it")
        lines.append(f"    {name} {tuple(s.shape)}: {s.model()}; {where}"
                     + (f" - {s.doc}" if s.doc else ""))
    return lines


def _rounding(t) -> list[str]:
    from limen.training.config import config_for
    from limen.training.plan import rounding

    try:
        return rounding(t.budget, config_for(t).rollouts_per_update)
    except ValueError:  # a bad PPO override: check-task names it
        return []


def _ppo_line(t) -> str:
    overrides = ", ".join(f"{k}={v}" for k, v in sorted(t.ppo.items()))
    return f"PPO with {overrides}" if overrides else "PPO with LIMEN's defaults"


def _hints_line(t) -> str:
    from limen.mutators.offline import LIBRARIES

    if not t.offline:
        return "none (only LLM mutators can evolve this task)"
    library = LIBRARIES.get(t.family)
    if library is None:
        return f"given, but family {t.family!r} has no gene library"
    try:
        return (f"{len(library.feature_names(t.offline))} features, "
                f"{len(library.reward_terms(t.offline))} reward terms")
    except Exception as e:
        return f"unreadable ({type(e).__name__}: {e}); limen check-task says more"
