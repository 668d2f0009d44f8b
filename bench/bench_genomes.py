"""Genomes as data against one program per genome (issue 40), measured in one run.

    python bench/bench_genomes.py runs [--task T] [--iterations N] [--batch G[,G2...]]
        [--today "extra limen evolve flags"] [--batched "extra flags"]

runs the same offline evolution twice, as today (a program per candidate, compiled) and
with ``--batch G`` (one trainer per task, genomes as data), each from an empty compile
cache (``--warm``: each twice on one cache, seeds 0 then 1, the second measured), and
prints both wall times, their ratio, and each run's best and median success.

    python bench/bench_genomes.py candidates [--task T] [--genomes G] [--scale S] [--envs E]

trains the same G offline genomes (budget x S) both ways in this process: one compile
and training each through ``evaluate_interface``, then all G in one ``Batch``. It prints
compile and training seconds, and each genome's success both ways.

    python bench/bench_genomes.py build [--task T] [--slots G]

builds the task's batch (state sampling, library, the library trainer's compile) in a
fresh process twice on one compile cache, empty at first: the compile a run pays once,
and what is left of it when an earlier run of the task filled the cache.

    python bench/bench_genomes.py chunk [--task T] [--genome JSON] [--widths 98,192]

times one genome's chunk of training in the library trainer at each width of φ, and as
its rendered program.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _evolve(out: Path, task: str, iterations: int, extra: list[str],
            cache: str | None = None) -> dict:
    cache = cache or tempfile.mkdtemp(prefix="limen-bench-cache-")  # empty unless given
    env = {**os.environ, "LIMEN_CACHE": cache}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    cmd = [sys.executable, "-m", "limen.cli", "evolve", "--task", task, "--mutator", "offline",
           "--iterations", str(iterations), "--out", str(out), *extra]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    records = [json.loads(x) for x in (out / "candidates.jsonl").read_text().splitlines()]
    fit = [x["fitness"] for x in records if x.get("ok")]
    return {"wall_s": wall, "records": len(records), "trained": len(fit),
            "best": max(fit, default=0.0), "median": statistics.median(fit) if fit else 0.0,
            "cmd": " ".join(cmd[2:])}


def runs(args) -> None:
    root = Path(args.root or tempfile.mkdtemp(prefix="limen-bench-genomes-"))

    def measured(name: str, extra: list[str]) -> dict:
        """The run from an empty compile cache; with --warm, from the cache that a first
        run (seed 0) filled, with another seed so its genomes are new: a user's second run
        on one machine, not a replay of the first."""
        if not args.warm:
            return _evolve(root / name, args.task, args.iterations, extra)
        cache = tempfile.mkdtemp(prefix="limen-bench-cache-")
        _line(f"{name} cold", _evolve(root / f"{name}-cold", args.task, args.iterations,
                                      [*extra, "--seed", "0"], cache))
        return _evolve(root / name, args.task, args.iterations, [*extra, "--seed", "1"],
                       cache)

    warm = " warm" if args.warm else ""
    today = measured("today", shlex.split(args.today))
    _line("today" + warm, today)
    for g in [int(x) for x in str(args.batch).split(",")]:
        batched = measured(f"batch{g}", ["--batch", str(g), *shlex.split(args.batched)])
        _line(f"batch {g}{warm}", batched)
        print(f"batch {g} / today wall time: {batched['wall_s'] / today['wall_s']:.2f} "
              f"({today['wall_s'] / batched['wall_s']:.2f}x faster)", flush=True)
    print(f"runs in {root}")


def _line(name: str, r: dict) -> None:
    print(f"{name:>9}: {r['wall_s']:7.1f} s  {r['records']} candidates ({r['trained']} "
          f"trained)  best {r['best']:.3f}  median {r['median']:.3f}   limen {r['cmd']}",
          flush=True)


def candidates(args) -> None:
    import random

    import numpy as np

    from limen.genomes.engine import Batch
    from limen.mutators.base import MutationContext
    from limen.mutators.offline import OfflineMutator
    from limen.safety.program import Interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg
    from limen.training.config import config_for
    from limen.training.evaluate import _transitions, evaluate_interface, passes_cascade

    cpu_linalg.install()
    task = load_task(args.task)
    b = task.budget
    budget = b._replace(full_steps=int(b.full_steps * args.scale),
                        cascade_steps=int(b.cascade_steps * args.scale),
                        **({"num_envs": args.envs} if args.envs else {}))
    cfg = config_for(task)
    _transitions(task)
    mutator, genomes = OfflineMutator(), []
    for i in range(args.genomes):  # children of the default, as a run's first proposals
        ctx = MutationContext(task, None, [], [], [], random.Random(f"bench:{i}"), i + 1)
        genomes.append(mutator.propose(ctx).meta["genome"])

    ordinary, t0 = [], time.perf_counter()
    for g in genomes:
        source = mutator.library(task).render(g, task.offline)
        out = evaluate_interface(task, Interface(source, source), budget, cfg).to_json()
        ordinary.append(out)
    ordinary_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    batch = Batch(task, budget, cfg, 0, len(genomes))
    build_s = time.perf_counter() - t0
    batch.assign([{"id": str(i), "genome": g} for i, g in enumerate(genomes)])
    live, result, done = set(range(len(genomes))), {}, 0
    while live:
        metrics = batch.chunk()
        done += 1
        for i in list(live):
            m = metrics[i]
            gate = (done == batch.trainer.cascade_chunks < batch.trainer.chunks
                    and not passes_cascade(m, budget))
            if gate or done == batch.trainer.chunks:
                result[i] = (float(np.mean(m["eval_success"])), "cascade" if gate else "full")
                live.discard(i)
        batch.assign([{"id": str(i), "genome": g} if i in live else None
                      for i, g in enumerate(genomes)])
    batched_s = time.perf_counter() - t0

    compile_s = sum(o["timings"].get("compile_s", 0) for o in ordinary)
    run_s = sum(o["timings"].get("run_s", 0) for o in ordinary)
    print(f"task {task.name}, {len(genomes)} genomes, budget x{args.scale} "
          f"({budget.full_steps:,} steps x {budget.seeds} seeds)")
    print(f"one program each: {ordinary_s:7.1f} s  (compile {compile_s:.1f} s, "
          f"training {run_s:.1f} s)")
    print(f"  one batch of {len(genomes)}: {batched_s:7.1f} s  (build and compile "
          f"{build_s:.1f} s, compile {batch.compile_s:.1f} s)")
    print(f"batched / one program each: {batched_s / ordinary_s:.2f}; candidates per hour "
          f"{3600 * len(genomes) / ordinary_s:.0f} one program each, "
          f"{3600 * len(genomes) / batched_s:.0f} batched")
    for i, (g, o) in enumerate(zip(genomes, ordinary)):
        print(f"  genome {i}: program {o['fitness']:.3f} at {o['stage']}, as data "
              f"{result[i][0]:.3f} at {result[i][1]}   {json.dumps(g, sort_keys=True)}")


def chunk(args) -> None:
    """One genome's chunk time as a program and in the library trainer at each width."""
    from limen.genomes import library
    from limen.genomes.engine import Batch
    from limen.safety.program import Interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg
    from limen.training.config import config_for
    from limen.training.evaluate import _transitions, evaluate_interface

    cpu_linalg.install()
    task = load_task(args.task)
    _transitions(task)
    budget = task.budget._replace(full_steps=args.steps, cascade_steps=args.steps, chunks=2)
    cfg, genome = config_for(task), json.loads(args.genome)
    for width in [int(w) for w in args.widths.split(",")]:
        library.WIDTH = width
        batch = Batch(task, budget, cfg, 0, 1)
        batch.assign([{"id": "g", "genome": genome}])
        batch.chunk()  # the first chunk's dispatch warms up
        t0 = time.perf_counter()
        batch.chunk()
        print(f"library trainer, width {batch.library.width}: "
              f"{time.perf_counter() - t0:.2f} s a chunk", flush=True)
    source = library.LIBRARIES[task.family].render(genome, task.offline)
    out = evaluate_interface(task, Interface(source, source), budget, cfg).to_json()
    print(f"the rendered program (obs_dim {out['obs_dim']}): "
          f"{out['timings']['run_s'] / len(out['curves']):.2f} s a chunk (mean of "
          f"{len(out['curves'])}, the first included), compile {out['timings']['compile_s']:.1f} s")


_BUILD = """
import json, sys, time
t0 = time.perf_counter()
from limen.genomes.engine import Batch
from limen.core.task import load_task
from limen.training import cpu_linalg
from limen.training.config import config_for
cpu_linalg.install()
task = load_task(sys.argv[1])
t1 = time.perf_counter()
b = Batch(task, task.budget, config_for(task), 0, int(sys.argv[2]))
print(json.dumps({"import_s": t1 - t0, "build_s": b.build_s, "compile_s": b.compile_s}))
"""


def build(args) -> None:
    cache = tempfile.mkdtemp(prefix="limen-bench-cache-")
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": cache}
    for name in ("empty cache", "warm cache"):
        r = subprocess.run([sys.executable, "-c", _BUILD, args.task, str(args.slots)],
                           env=env, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(r.stderr[-3000:])
        t = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{args.task}, {args.slots} slots, {name}: build {t['build_s']:.1f} s, of which "
              f"compile {t['compile_s']:.1f} s (imports and task {t['import_s']:.1f} s)",
              flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("runs")
    r.add_argument("--task", default="gridworld-easy")
    r.add_argument("--iterations", type=int, default=4)
    r.add_argument("--batch", default="4", help="G, or several: 8,16")
    r.add_argument("--root", default=None, help="where the runs go (a temporary folder)")
    r.add_argument("--today", default="", help="extra flags of the run as today")
    r.add_argument("--batched", default="", help="extra flags of the batched run")
    r.add_argument("--warm", action="store_true",
                   help="run each twice on one compile cache and compare the second runs")
    c = sub.add_parser("candidates")
    c.add_argument("--task", default="gridworld-easy")
    c.add_argument("--genomes", type=int, default=4)
    c.add_argument("--scale", type=float, default=1.0, help="of the task's budget")
    c.add_argument("--envs", type=int, default=None, help="environments per seed (the task's)")
    b = sub.add_parser("build")
    b.add_argument("--task", default="gridworld-medium")
    b.add_argument("--slots", type=int, default=8)
    k = sub.add_parser("chunk")
    k.add_argument("--task", default="gridworld-easy")
    k.add_argument("--genome", default='{"obs": ["view7"], "reward": {"sparse": 1.0}}')
    k.add_argument("--widths", default="98,192")
    k.add_argument("--steps", type=int, default=262144, help="per seed, in 2 chunks")
    args = p.parse_args()
    {"runs": runs, "candidates": candidates, "build": build, "chunk": chunk}[args.what](args)


if __name__ == "__main__":
    main()
