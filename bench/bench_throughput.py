"""Candidate throughput of the real loop with K workers per GPU, K = 1, 2, 4, 8, one run.

    python bench/bench_throughput.py --task gridworld-medium --candidates 12 --ks 1,2,4,8
    python bench/bench_throughput.py --task gridworld-medium --candidates 31 --ks 4   # 30 its
    python bench/bench_throughput.py --task gridworld-easy --candidates 4 --ks 1,2 \\
        --device "" --full-steps 4096 --cascade-steps 2048      # CPU: K CPU workers

Each K runs a fresh offline evolution (the default plus ``candidates - 1`` mutations, seed
0) through ``Evolution.run`` exactly as ``limen evolve --devices D --workers-per-device K``
does, with an empty XLA cache of its own, so no K reuses another's compiles. Prints, per K:
wall seconds, candidates per hour, amortised seconds per candidate, the mean check /
compile / run split (a worker's first candidate apart from later ones), mean GPU
utilisation (nvidia-smi, sampled each second) and the speed-up over the first K; with the
device model. ``--json`` keeps the table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def gpu_model(device: str) -> str:
    if not device:
        import platform
        return f"CPU only: {platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    try:
        out = subprocess.run(["nvidia-smi", "-i", device, "--query-gpu=name",
                              "--format=csv,noheader"], capture_output=True, text=True, timeout=20)
        return out.stdout.strip() or "unknown GPU"
    except (OSError, subprocess.SubprocessError):
        return "unknown GPU (no nvidia-smi)"


class Utilisation(threading.Thread):
    """Samples the GPU's utilisation (%) each second while a configuration runs."""

    def __init__(self, device: str):
        super().__init__(daemon=True)
        self.device, self.samples, self.stop = device, [], threading.Event()

    def run(self):
        while self.device and not self.stop.wait(1.0):
            try:
                out = subprocess.run(["nvidia-smi", "-i", self.device,
                                      "--query-gpu=utilization.gpu", "--format=csv,noheader,nounits"],
                                     capture_output=True, text=True, timeout=10)
                self.samples.append(float(out.stdout.strip()))
            except (OSError, ValueError, subprocess.SubprocessError):
                return

    def mean(self):
        return round(statistics.fmean(self.samples), 1) if self.samples else None


def _mean(values):
    values = [v for v in values if v is not None]
    return round(statistics.fmean(values), 2) if values else None


def split(records):
    """Mean check / compile / run seconds; the check of a worker's first candidate apart."""
    trained = sorted((r for r in records if r.get("timings", {}).get("compile_s") is not None),
                     key=lambda r: r["finished"])
    seen, first, later = set(), [], []
    for r in trained:
        who = json.dumps(r.get("worker"), sort_keys=True)
        (later if who in seen else first).append(r)
        seen.add(who)
    t = lambda rs, k: _mean([r["timings"].get(k) for r in rs])  # noqa: E731
    return {"check_first_s": t(first, "check_s"), "check_later_s": t(later, "check_s"),
            "compile_first_s": t(first, "compile_s"), "compile_later_s": t(later, "compile_s"),
            "run_s": t(trained, "run_s")}


def one(task, candidates, k, device, budget, root: Path, cache: Path | None):
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    if cache is not None:  # this configuration's own XLA cache, inherited by its workers
        os.environ["JAX_COMPILATION_CACHE_DIR"] = str(cache)
    s = Settings(task=task, iterations=candidates - 1, budget=budget, seconds=1800,
                 memory_mb=60_000, devices=[device] if device else [],
                 workers=1 if device else k, workers_per_device=k)
    util = Utilisation(device)
    util.start()
    t0 = time.time()
    best = Evolution(s, RunStore(root)).run()
    wall = time.time() - t0
    util.stop.set()
    records = RunStore(root).load()
    return {"k": k, "candidates": len(records), "trained": sum(bool(r.get("ok")) for r in records),
            "wall_s": round(wall, 1), "per_hour": round(3600 * len(records) / wall, 1),
            "s_per_candidate": round(wall / max(1, len(records)), 1),
            **split(records), "gpu_util_pct": util.mean(),
            "best": round(best["fitness"], 3) if best else None,
            "mean_fitness": _mean([r["fitness"] for r in records if r.get("ok")])}


def table(rows, base):
    head = ("K", "cands", "wall s", "cand/h", "s/cand", "check 1st/later", "compile 1st/later",
            "run", "GPU %", "best", "speed-up")
    lines = [" | ".join(head), " | ".join("---" for _ in head)]
    for r in rows:
        lines.append(" | ".join(str(x) for x in (
            r["k"], r["candidates"], r["wall_s"], r["per_hour"], r["s_per_candidate"],
            f"{r['check_first_s']}/{r['check_later_s']}",
            f"{r['compile_first_s']}/{r['compile_later_s']}", r["run_s"], r["gpu_util_pct"],
            r["best"], round(r["per_hour"] / base["per_hour"], 2))))
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="gridworld-medium")
    p.add_argument("--candidates", type=int, default=12)
    p.add_argument("--ks", default="1,2,4,8", help="workers per device to compare")
    p.add_argument("--device", default="0", help="GPU id; empty: K CPU workers instead")
    p.add_argument("--shared-cache", action="store_true",
                   help="one XLA cache for every K (later Ks then reuse earlier compiles)")
    p.add_argument("--keep", default=None, help="keep the run directories under this folder")
    p.add_argument("--json", default=None)
    for flag in ("full-steps", "cascade-steps", "seeds", "num-envs"):
        p.add_argument(f"--{flag}", type=int, default=None)
    a = p.parse_args()
    import jax
    jax.config.update("jax_platforms", "cpu")  # this process only keeps records
    budget = {k: v for k in ("full_steps", "cascade_steps", "seeds", "num_envs")
              if (v := getattr(a, k)) is not None}
    ks = [int(k) for k in a.ks.split(",") if k]
    model = gpu_model(a.device)
    print(f"{a.task}: {a.candidates} candidates per K on {model}; budget overrides {budget}",
          flush=True)
    rows = []
    tmp = Path(a.keep or tempfile.mkdtemp(prefix="limen-throughput-"))
    shared = tmp / "xla-shared" if a.shared_cache else None
    for k in ks:
        cache = shared or tmp / f"xla-k{k}"
        row = one(a.task, a.candidates, k, a.device, budget, tmp / f"run-k{k}", cache)
        rows.append(row)
        print(json.dumps(row), flush=True)
        if a.json:  # after each K, so a call cut off at its limit keeps the finished rows
            Path(a.json).write_text(json.dumps({"task": a.task, "device": model, "budget": budget,
                                                "candidates": a.candidates, "rows": rows}, indent=1))
    print(f"\n{a.task}, {model}, {a.candidates} candidates per K, budget overrides {budget}")
    print(table(rows, rows[0]))
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
