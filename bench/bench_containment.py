"""A candidate's check + compile, traced behind the wall against traced in-process (the path
before issue 55), measured in one run; prints the ratio.

    python bench/bench_containment.py [--task gridworld-easy] [--rounds 2]

Each round checks and compiles the task's default interface three ways, in turn:
``inproc`` (``trace_interface`` here, as candidates were before), ``walled`` (a tracing
process that was started and warmed while the previous candidate trained: what an
evolution's worker does) and ``cold`` (a tracing process started for the candidate).
Each compile is of a fresh trainer (the persistent compile cache is off), so the three
pay the same XLA work; the ratio is walled / inproc (the issue's aim: within ~1.2).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
os.environ["LIMEN_TRACER_SPARE"] = "1"
os.environ["LIMEN_TRACE_CACHE"] = "off"  # every round traces (the cache would answer it)

import jax  # noqa: E402

from limen.safety import graphs  # noqa: E402
from limen.safety.program import Interface, run_checks, trace_interface  # noqa: E402
from limen.core.task import load_task  # noqa: E402
from limen.training.config import config_for  # noqa: E402
from limen.training.evaluate import _transitions, with_privileged  # noqa: E402
from limen.training.trainer import compile_trainer, make_trainer  # noqa: E402


def check_and_compile(task, iface, trans, how: str) -> tuple[float, float]:
    """(check seconds, compile seconds) of one candidate."""
    t0 = time.perf_counter()
    if how == "inproc":
        checked = trace_interface(iface, task.constants, lambda: trans, task.sense, task.sensors)
    else:
        if how == "cold":
            graphs._SPARES.clear()
            os.environ["LIMEN_TRACER_SPARE"] = "0"
        checked = graphs.traced_interface(task, iface, trans)
        os.environ["LIMEN_TRACER_SPARE"] = "1"
    checked.notes += run_checks(checked, *trans)
    t1 = time.perf_counter()
    observe, extra = with_privileged(task, checked, trans)
    trainer = make_trainer(task, observe, checked.compute_reward, checked.obs_dim, task.budget,
                           config_for(task), extra)
    compile_trainer(trainer, jax.random.split(jax.random.key(0), task.budget.seeds))
    return t1 - t0, time.perf_counter() - t1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="gridworld-easy")
    ap.add_argument("--observe", default="sim")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    task = load_task(args.task, args.observe)
    trans = _transitions(task)
    iface = Interface(task.default_observation, task.default_reward)
    graphs.prestart_tracer(task, trans)
    time.sleep(6)  # the spare warms while "the previous candidate trains"
    rows = {"inproc": [], "walled": [], "cold": []}
    for _ in range(args.rounds):
        for how in rows:
            rows[how].append(check_and_compile(task, iface, trans, how))
            time.sleep(6)  # the next spare warms up, as it would during training
    print(f"{args.task} ({args.observe}), {args.rounds} rounds, {jax.default_backend()}, "
          f"{os.cpu_count()} cores")
    print(f"{'path':8} {'check s':>8} {'compile s':>10} {'total s':>8}")
    total = {}
    for how, got in rows.items():
        c = statistics.mean(g[0] for g in got)
        k = statistics.mean(g[1] for g in got)
        total[how] = c + k
        print(f"{how:8} {c:8.2f} {k:10.2f} {c + k:8.2f}")
    print(f"ratio walled/inproc {total['walled'] / total['inproc']:.2f}, "
          f"cold/inproc {total['cold'] / total['inproc']:.2f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
