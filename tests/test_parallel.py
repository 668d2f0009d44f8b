"""Several candidates at once: K workers per device, each candidate evaluated once,
results recorded as they finish through the same loop; a killed driver resumes."""

import json
import os
import signal
import subprocess
import sys

from conftest import TINY
from test_evolve import GOOD, SYNTAX, Scripted, _tiny_flags, start_until_recorded

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.evolution.parallel import worker_envs
from limen.safety.sandbox import Worker
from limen.core.store import RunStore


def test_each_worker_gets_its_own_device_and_a_share_of_it():
    assert worker_envs(["0", "3"], 1) == [{"CUDA_VISIBLE_DEVICES": "0"},
                                          {"CUDA_VISIBLE_DEVICES": "3"}]
    assert worker_envs([], 3) == [{}, {}, {}]
    shared = worker_envs(["1"], 1, per_device=4)
    assert [e["CUDA_VISIBLE_DEVICES"] for e in shared] == ["1"] * 4
    assert all(e["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false" for e in shared)
    assert sum(float(e["XLA_PYTHON_CLIENT_MEM_FRACTION"]) for e in shared) <= 0.9 + 1e-9
    with Worker(env={"CUDA_VISIBLE_DEVICES": "3"}) as w:
        assert w.run("sandbox_jobs:environment", {"name": "CUDA_VISIBLE_DEVICES"}).value == "3"


def test_default_workers_per_device_is_the_tasks_within_the_cpu(tmp_path, monkeypatch):
    """Each worker compiles on the CPU: the task's default K is cut to one per two cores
    per GPU; a K the user gives is kept."""
    def k(cores, devices, given=None):
        monkeypatch.setattr(os, "cpu_count", lambda: cores)
        s = Settings(task="gridworld-easy", devices=devices, workers_per_device=given)
        return Evolution(s, RunStore(tmp_path / "run"), worker=object()).workers_per_device()

    assert k(16, ["0"]) == 8
    assert k(64, ["0"]) == 8
    assert k(16, ["0", "1"]) == 4
    assert k(2, ["0"]) == 1
    assert k(2, ["0"], given=3) == 3


def test_two_workers_per_device_evaluate_every_candidate_once_and_resume(tmp_path):
    settings = Settings(task="gridworld-easy", iterations=4, budget=TINY, seconds=300,
                        memory_mb=4000, devices=["0"], workers_per_device=2)  # JAX on CPU here
    mutator = Scripted([GOOD, SYNTAX, GOOD, None])
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=mutator)
    evo.run()
    records = RunStore(tmp_path / "run").load()
    assert sorted(r["id"] for r in records) == [f"c{i:04d}" for i in range(5)]
    by_id = {r["id"]: r for r in records}
    assert by_id["c0002"]["stage"] == "syntax" and by_id["c0004"]["stage"] == "mutate"
    trained = [r for r in records if r.get("ok")]
    assert len(trained) == 3 and all(r["fitness"] >= 0 for r in trained)
    assert {r["worker"]["CUDA_VISIBLE_DEVICES"] for r in trained} == {"0"}
    # c0000 and c0001 were proposed together, one to each slot of the one device
    assert {by_id["c0000"]["worker"]["slot"], by_id["c0001"]["worker"]["slot"]} == {0, 1}
    settings.iterations = 5  # resume: only the new iteration runs
    again = Evolution(settings, RunStore(tmp_path / "run"), mutator=Scripted([GOOD]))
    again.run()
    assert [r["id"] for r in RunStore(tmp_path / "run").load()][5:] == ["c0005"]


def test_killed_parallel_driver_resumes_without_evaluating_anything_twice(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "limen.cli", "evolve", "--task", "gridworld-easy",
           "--iterations", "5", "--out", str(out), "--devices", "0",
           "--workers-per-device", "2", *_tiny_flags()]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc, log = start_until_recorded(cmd, env, out, 2)
    os.kill(proc.pid, signal.SIGKILL)  # the driver alone: its workers are orphaned mid-job
    proc.wait()
    before = [json.loads(line) for line in log.read_text().splitlines()]
    assert 2 <= len(before) < 6
    done = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    after = [json.loads(line) for line in log.read_text().splitlines()]
    assert after[:len(before)] == before  # finished candidates kept as they were
    ids = [r["id"] for r in after]
    assert sorted(ids) == [f"c{i:04d}" for i in range(6)]  # each evaluated exactly once
    assert {r["worker"]["slot"] for r in after[len(before):] if r.get("worker")} <= {0, 1}


def test_while_the_default_trains_zero_elites_are_not_parents(tmp_path):
    """Three workers start the default and two children at once; a child stopped at the
    cascade (success 0) must not become every later candidate's parent before the default
    is told."""
    evo = Evolution(Settings(task="gridworld-easy"), RunStore(tmp_path / "run"), worker=object())
    zero = {"id": "c0002", "iteration": 2, "fitness": 0.0, "obs_dim": 48, "reward_nodes": 109}
    evo.archive.add(zero)
    evo.records.append(zero)
    assert evo.context(3).parent["id"] == "c0000"
    assert evo.context(3).parent["observation"] == evo.task.default_observation
    evo.records.append({"id": "c0000", "iteration": 0, "ok": False})  # told, and it failed
    assert evo.context(4).parent["id"] == "c0002"  # nothing better is coming


def test_progress_names_the_candidate_each_result_is_for():
    """Parallel results arrive out of order: each result line says whose it is."""
    from io import StringIO

    from rich.console import Console

    from limen.report.display import Progress
    out = StringIO()
    show = Progress(4, Console(file=out, width=200))
    for i in (1, 2):
        show("start", id=f"c000{i}", iteration=i, parent="c0000", note=f"mutation {i}")
    stats = {"elites": 1}
    show("done", record={"id": "c0001", "ok": True, "fitness": 0.5, "per_seed": [0.5],
                         "stage": "full", "obs_dim": 4, "reward_nodes": 9, "seconds": 3},
         status="new", best={"fitness": 0.5}, stats=stats)
    show("done", record={"id": "c0002", "ok": False, "stage": "check", "error": "boom"},
         status="failed", best={"fitness": 0.5}, stats=stats)
    lines = out.getvalue().splitlines()
    assert "-> c0001 success 0.500" in lines[2] and "-> c0002 failed at check: boom" in lines[4]
