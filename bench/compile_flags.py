"""Per-candidate seconds (check / compile / run) under several XLA flag sets, one process each.

    python bench/compile_flags.py [--task gridworld-easy]
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

BENCH = str(Path(__file__).resolve().parent)  # offline_chain.py
FLAGSETS = {
    "xla-default": "",
    "no-autotune": "--xla_gpu_autotune_level=0",
    "no-autotune-no-triton-gemm": "--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false",
}

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[2])
from limen.training.evaluate import evaluate_interface
from limen.task import load_task
from limen.training import cpu_linalg
from offline_chain import offline_chain
cpu_linalg.install()
task = load_task(sys.argv[1])
r = evaluate_interface(task, offline_chain(task, 6)[-1])
print(json.dumps({**r["timings"], "fitness": r["fitness"], "stage": r["stage"],
                  "process_s": time.perf_counter() - t0}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="gridworld-easy")
    args = ap.parse_args()
    for name, flags in FLAGSETS.items():
        env = {**os.environ, "XLA_FLAGS": (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()}
        out = subprocess.run([sys.executable, "-c", CHILD, args.task, BENCH], env=env,
                             capture_output=True, text=True)
        line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else out.stderr[-500:]
        try:
            t = json.loads(line)
            print(f"{name:28s} check {t['check_s']:5.1f}  compile {t['compile_s']:5.1f}  run "
                  f"{t['run_s']:5.1f}  total {t['total_s']:5.1f}  process {t['process_s']:5.1f}  "
                  f"success {t['fitness']:.2f} ({t['stage']})", flush=True)
        except (json.JSONDecodeError, KeyError):
            print(f"{name:28s} failed: {line}", flush=True)


if __name__ == "__main__":
    main()
