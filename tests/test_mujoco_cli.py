"""`limen evolve --task go1-push --mutator offline` from the command line on the CPU.

MJX compiles for minutes on the CPU and training 256 steps takes seconds, so the run
uses XLA's cheaper CPU compile (measured on this machine: a Go1 candidate's compile
136 s -> 80 s) and the budget of the ROS test on go1-push (tests/test_ros_mujoco.py),
whose candidates are the same graphs and come from the XLA cache this run fills.
"""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

GO1_BUDGET = dict(num_envs=16, num_steps=8, full_steps=256, cascade_steps=256, chunks=1,
                  seeds=1, eval_episodes=2, cascade_threshold=0.0)
CPU_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"


def cpu_env() -> dict:
    flags = f"{CPU_XLA_FLAGS} {os.environ.get('XLA_FLAGS', '')}".strip()
    return {**os.environ, "XLA_FLAGS": flags, "PYTHONUNBUFFERED": "1"}


def test_offline_evolution_of_go1_from_the_cli(tmp_path):
    out = tmp_path / "go1"
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in GO1_BUDGET.items()]
    r = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--task", "go1-push",
                        "--mutator", "offline", "--iterations", "1", "--seconds", "600",
                        "--out", str(out), *flags], env=cpu_env(), capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    recs = [json.loads(line) for line in (out / "candidates.jsonl").read_text().splitlines()]
    assert [x["id"] for x in recs] == ["c0000", "c0001"]
    assert all(x["ok"] and x["stage"] == "full" and x["steps_per_seed"] == 256 for x in recs)
    child = recs[1]
    genome = child["meta"]["genome"]  # an offline edit of the default genome, recorded
    assert child["parent"] == "c0000" and child["note"] and genome["obs"] and genome["reward"]
    from limen_tasks.go1_push import OFFLINE
    assert genome != OFFLINE["default"] and child["meta"]["ops"]
    assert "from the genome" in (out / "code" / "c0001.py").read_text()
    assert (out / "best_interface.py").is_file() and "best success" in r.stdout
