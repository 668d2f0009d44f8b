"""The worker contains jobs that hang, hog memory, crash or raise, and keeps serving."""

import os
import time

import pytest

from limen.safety.sandbox import Limits, Worker


@pytest.fixture(scope="module")
def worker():
    with Worker(Limits(seconds=20, memory_mb=600)) as w:
        yield w


def test_result_and_progress(worker):
    seen = []
    out = worker.run("sandbox_jobs:echo", {"value": 7}, on_progress=lambda **m: seen.append(m))
    assert out.ok and out.value["value"] == 7
    assert out.value["pid"] != os.getpid()
    assert seen == [{"stage": "echo"}]


def test_hang_is_stopped_at_the_time_limit(worker):
    t0 = time.monotonic()
    out = worker.run("sandbox_jobs:hang", {}, limits=Limits(seconds=2, memory_mb=600))
    assert not out.ok and out.kind == "timeout" and "longer than 2 s" in out.error
    assert time.monotonic() - t0 < 10


def test_memory_hog_is_stopped(worker):
    out = worker.run("sandbox_jobs:hog", {})
    assert not out.ok and out.kind == "memory" and "600 MB" in out.error


def test_segfault_is_a_crash_with_the_signal(worker):
    out = worker.run("sandbox_jobs:segfault", {})
    assert not out.ok and out.kind == "crash" and "SIGSEGV" in out.error


def test_exception_comes_back_with_its_traceback(worker):
    out = worker.run("sandbox_jobs:boom", {})
    assert not out.ok and out.kind == "error" and "boom from the job" in out.error
    assert "RuntimeError" in out.trace


def test_worker_serves_again_after_every_failure(worker):
    out = worker.run("sandbox_jobs:echo", {"value": "again"})
    assert out.ok and out.value["value"] == "again"


def test_a_tasks_xla_flags_reach_its_worker_and_the_users_come_last(monkeypatch, tmp_path):
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore
    from limen.core.task import load_task, worker_env

    task = load_task("gridworld-easy")
    assert "--xla_gpu_autotune_level=0" in task.xla_flags
    # XLA keeps the last of a repeated flag, so the user's own setting wins.
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_autotune_level=4")
    evo = Evolution(Settings(task=task.name), RunStore(tmp_path / "run"))
    # and the spare tracing process that overlaps each candidate's training
    assert evo.worker.env == worker_env(task, {"LIMEN_TRACER_SPARE": "1"})
    with Worker(Limits(seconds=20, memory_mb=600), env=evo.worker.env) as w:
        out = w.run("sandbox_jobs:environment", {"name": "XLA_FLAGS"})
    assert out.ok
    assert out.value.split() == task.xla_flags.split() + ["--xla_gpu_autotune_level=4"]


def test_a_warmup_runs_first_in_each_fresh_child_and_is_not_charged_to_the_job():
    with Worker(Limits(seconds=2), warmup=("sandbox_jobs:nap", {"seconds": 1.5})) as w:
        first = w.run("sandbox_jobs:nap", {"seconds": 1.0})  # 2.5 s with the warm-up
        again = w.run("sandbox_jobs:nap", {"seconds": 0})
        assert first.ok and first.seconds < 1.9 and 1.4 < first.warmup_s < 4
        assert again.ok and again.warmup_s is None and again.value == first.value  # same child
        w.run("sandbox_jobs:segfault", {})
        w.start()  # the restarted child warms up while this thread sleeps
        time.sleep(3.5)
        third = w.run("sandbox_jobs:nap", {"seconds": 0})
        assert third.ok and third.value != first.value and third.warmup_s < 1.0


def test_a_warmup_may_outlast_the_jobs_limit(monkeypatch):
    import limen.safety.sandbox
    monkeypatch.setattr(limen.safety.sandbox, "WARMUP_SECONDS", 3.0)
    with Worker(Limits(seconds=1), warmup=("sandbox_jobs:nap", {"seconds": 2})) as w:
        out = w.run("sandbox_jobs:nap", {"seconds": 0})
        hang = w.run("sandbox_jobs:hang", {})
    assert out.ok and out.warmup_s > 1.9
    assert hang.kind == "timeout" and "longer than 1 s" in hang.error


def test_a_warmup_that_fails_leaves_the_job_to_run_cold():
    with Worker(Limits(seconds=5), warmup=("sandbox_jobs:segfault", {})) as w:
        out = w.run("sandbox_jobs:echo", {"value": 3})
    assert out.ok and out.value["value"] == 3 and out.warmup_s is not None
