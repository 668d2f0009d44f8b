"""Per-candidate seconds (check / compile / run) under several XLA flag sets, one process each,
each with an empty compile cache, and each row's compile and run time over the first row's.

    python bench/compile_flags.py [--task gridworld-easy]          # the GPU flag sets
    JAX_PLATFORMS=cpu python bench/compile_flags.py --cpu [--task reacher-reach]
        [--default --seeds 1]   # the task's default interface, one seed, no cascade cut
        [--sets cpu-opt1,cpu-opt1-classic-emitters]   # these rows only, in this order
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

BENCH = str(Path(__file__).resolve().parent)  # offline_chain.py
FLAGSETS = {
    "xla-default": "",
    "no-autotune": "--xla_gpu_autotune_level=0",
    "no-autotune-no-triton-gemm": "--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false",
}
# CPU: LLVM's optimisation level of XLA's CPU backend (3 unless set). tests/conftest.py
# runs the suite at 1, where compiling is most of a test's time (results/README.md).
CPU_FLAGSETS = {
    "xla-default": "",
    "cpu-opt1": "--xla_backend_optimization_level=1",
    "cpu-opt0": "--xla_backend_optimization_level=0",
    "cpu-opt1-classic-emitters": "--xla_backend_optimization_level=1 "
                                 "--xla_cpu_use_fusion_emitters=false",
    "cpu-opt1-classic-no-region": "--xla_backend_optimization_level=1 "
                                  "--xla_cpu_use_fusion_emitters=false "
                                  "--xla_cpu_copy_insertion_use_region_analysis=false",
}

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[2])
from limen.training.evaluate import evaluate_interface
from limen.core.task import load_task
from limen.safety.program import Interface
from limen.training import cpu_linalg
from offline_chain import offline_chain
cpu_linalg.install()
task = load_task(sys.argv[1])
budget = task.budget
if sys.argv[4] != "0":
    budget = budget._replace(seeds=int(sys.argv[4]), cascade_threshold=0.0)
iface = (Interface(task.default_observation, task.default_reward) if sys.argv[3] == "default"
         else offline_chain(task, 6)[-1])
r = evaluate_interface(task, iface, budget).to_json()
print(json.dumps({**r["timings"], "fitness": r["fitness"], "stage": r["stage"],
                  "process_s": time.perf_counter() - t0}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="gridworld-easy")
    ap.add_argument("--cpu", action="store_true", help="the CPU flag sets")
    ap.add_argument("--default", action="store_true",
                    help="the task's default interface (else the offline chain's sixth)")
    ap.add_argument("--seeds", type=int, default=0,
                    help="seeds, with no cascade cut (0: the task's budget as it is)")
    ap.add_argument("--sets", default="", help="comma-separated flag set names (all if empty)")
    args = ap.parse_args()
    first = None
    sets = CPU_FLAGSETS if args.cpu else FLAGSETS
    wanted = args.sets.split(",") if args.sets else list(sets)
    for name, flags in ((n, sets[n]) for n in wanted):
        env = {**os.environ, "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()}
        with tempfile.TemporaryDirectory() as cache:  # no row compiles from another's cache
            env["JAX_COMPILATION_CACHE_DIR"] = cache
            out = subprocess.run([sys.executable, "-c", CHILD, args.task, BENCH,
                                  "default" if args.default else "chain", str(args.seeds)],
                                 env=env, capture_output=True, text=True)
        line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else out.stderr[-500:]
        try:
            t = json.loads(line)
            print(f"{name:28s} check {t['check_s']:5.1f}  compile {t['compile_s']:5.1f}  run "
                  f"{t['run_s']:5.1f}  total {t['total_s']:5.1f}  process {t['process_s']:5.1f}  "
                  f"success {t['fitness']:.2f} ({t['stage']})", flush=True)
            first = first or t
            print(f"{'':28s} compile x{t['compile_s'] / first['compile_s']:.2f}  run "
                  f"x{t['run_s'] / first['run_s']:.2f} of the first row", flush=True)
        except (json.JSONDecodeError, KeyError):
            print(f"{name:28s} failed: {line}", flush=True)


if __name__ == "__main__":
    main()
