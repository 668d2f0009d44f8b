"""Candidates per hour with 1 and with N evaluators on one machine, same workload.

    python bench/bench_parallel.py --task gridworld-easy --candidates 8 --devices 0,1
    python bench/bench_parallel.py --task gridworld-easy --candidates 6 --workers 2 \\
        --full-steps 65536 --cascade-steps 32768     # CPU: N workers, no GPU pinning

Each configuration runs a fresh offline evolution of the same length (the default plus
``candidates - 1`` mutations, seed 0) in its own run directory; the ratio of the rates
is the scaling, and efficiency is that ratio over N. Prints one JSON line per run and
a summary table.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def one(task, candidates, budget, devices, workers, root):
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    s = Settings(task=task, iterations=candidates - 1, budget=budget, devices=devices,
                 workers=workers)
    t0 = time.time()
    Evolution(s, RunStore(root)).run()
    seconds = time.time() - t0
    records = RunStore(root).load()
    return {"evaluators": len(devices) or workers, "candidates": len(records),
            "trained": sum(1 for r in records if r.get("ok")), "seconds": round(seconds, 1),
            "per_hour": round(3600 * len(records) / seconds, 1)}


def main():
    import jax

    p = argparse.ArgumentParser()
    p.add_argument("--task", default="gridworld-easy")
    p.add_argument("--candidates", type=int, default=8)
    p.add_argument("--devices", default="", help="GPU ids for the N-evaluator run")
    p.add_argument("--workers", type=int, default=2, help="CPU workers when no --devices")
    p.add_argument("--full-steps", type=int, default=None)
    p.add_argument("--cascade-steps", type=int, default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    jax.config.update("jax_platforms", "cpu")  # this process only keeps records
    budget = {k: v for k, v in (("full_steps", a.full_steps),
                                ("cascade_steps", a.cascade_steps)) if v}
    devices = [d for d in a.devices.split(",") if d]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (devs, workers) in enumerate([(devices[:1], 1), (devices, a.workers)]):
            row = one(a.task, a.candidates, budget, devs, workers, Path(tmp) / f"run{i}")
            print(json.dumps(row), flush=True)
            rows.append(row)
    base, many = rows
    speedup = many["per_hour"] / base["per_hour"]
    summary = {"task": a.task, "budget": budget, "one": base, "many": many,
               "speedup": round(speedup, 2),
               "efficiency": round(speedup / many["evaluators"], 2)}
    print(f"{a.task}: {base['per_hour']} candidates/h with 1 evaluator, {many['per_hour']} "
          f"with {many['evaluators']}: speedup {speedup:.2f}, efficiency "
          f"{summary['efficiency']:.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
