"""A worker holds no secrets, no inherited descriptors, no network, and a bounded process tree."""

import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from limen.safety.isolation import _dead  # gone, or a zombie waiting for its reaper
from limen.safety.sandbox import Limits, Worker

REPO = Path(__file__).resolve().parents[1]
SECRETS = {"ANTHROPIC_API_KEY": "sk-ant-parent-secret", "OPENAI_API_KEY": "sk-openai-secret",
           "FOO_TOKEN": "foo-token-value", "HTTPS_PROXY": "http://proxy.example:3128",
           "http_proxy": "http://proxy.example:3128", "DB_PASSWORD": "hunter2-value"}


def test_a_job_sees_none_of_the_parents_secrets_but_what_jax_and_the_caller_need(monkeypatch):
    for name, value in SECRETS.items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.225")
    monkeypatch.setenv("LIMEN_MENAGERIE", "/opt/menagerie")
    monkeypatch.setenv("SOME_UNLISTED_SETTING", "dropped")
    with Worker(env={"CUDA_VISIBLE_DEVICES": "2", "MY_JOB_SETTING": "kept"}) as w:
        out = w.run("sandbox_jobs:environ", {})
    assert out.ok, out.error
    names = set(out.value["names"])
    assert not names & set(SECRETS)
    assert not any(v in out.value["raw"] for v in SECRETS.values())  # not even in /proc
    assert {"CUDA_VISIBLE_DEVICES", "MY_JOB_SETTING", "XLA_PYTHON_CLIENT_MEM_FRACTION",
            "LIMEN_MENAGERIE", "JAX_PLATFORMS", "PATH", "HOME"} <= names
    assert "SOME_UNLISTED_SETTING" not in names


@pytest.mark.parametrize("name", ["OPENAI_API_KEY", "GITHUB_TOKEN", "AWS_SECRET_ACCESS_KEY",
                                  "PGPASSWORD", "https_proxy", "NO_PROXY"])
def test_a_secret_passed_explicitly_is_refused_by_name(name):
    with pytest.raises(ValueError, match=name):
        Worker(env={name: "value"})


def test_an_inheritable_descriptor_of_the_parent_does_not_reach_the_job(tmp_path):
    secret_file = tmp_path / "parent-only.txt"
    fd = os.open(secret_file, os.O_CREAT | os.O_RDWR)
    read, write = os.pipe()
    try:
        for f in (fd, read, write):
            os.set_inheritable(f, True)
        with Worker() as w:
            out = w.run("sandbox_jobs:open_fds", {})
            log = os.readlink(f"/proc/self/fd/{w._log.fileno()}")
    finally:
        for f in (fd, read, write):
            os.close(f)
    assert out.ok, out.error
    targets = [t for t in out.value.values() if not t.startswith("/proc/")]  # the listing's
    assert str(secret_file) not in targets and not any(t.startswith("pipe:") for t in targets)
    assert sorted(targets, key=str) == sorted(["/dev/null", log, log] + [
        t for t in targets if t.startswith("socket:")]) and len(targets) == 4
    assert log.endswith("(deleted)")  # the log has no name: a killed parent leaves no file


def test_a_crashed_jobs_last_output_comes_back_from_the_nameless_log():
    with Worker(Limits(seconds=60)) as w:
        out = w.run("sandbox_jobs:print_and_exit", {"text": "last words", "code": 3})
    assert not out.ok and out.kind == "crash" and "status 3" in out.error
    assert "last words" in out.trace


def _kernel_gives_a_network_namespace() -> bool:
    cmd = ["unshare", "-n", "true"] if os.geteuid() == 0 else ["unshare", "-rn", "true"]
    return shutil.which("unshare") is not None and subprocess.run(
        cmd, capture_output=True).returncode == 0


@pytest.fixture
def listener():
    server = socket.create_server(("127.0.0.1", 0))
    got = []

    def accept():
        try:
            conn, _ = server.accept()
            got.append(conn.recv(100))
            conn.close()
        except OSError:
            pass
    threading.Thread(target=accept, daemon=True).start()
    yield server.getsockname()[1], got
    server.close()


def test_a_job_cannot_reach_a_listener_on_the_parents_loopback(listener):
    port, got = listener
    with Worker() as w:
        out = w.run("sandbox_jobs:connect", {"port": port})
        net = w.isolation["network"]
    if not net.startswith("none"):
        assert not _kernel_gives_a_network_namespace(), f"unshare works here, worker: {net}"
        pytest.skip(f"this kernel gives no network namespace: {net}")
    assert out.ok and out.value != "connected" and "unreachable" in out.value, out.value
    assert got == []


def test_the_same_connect_succeeds_when_the_network_is_asked_for(listener):
    port, got = listener
    with Worker(Limits(network=True)) as w:
        out = w.run("sandbox_jobs:connect", {"port": port})
        assert w.isolation["network"].startswith("host network")
    assert out.value == "connected"


def test_a_job_that_forks_past_the_process_limit_is_stopped_with_all_it_started():
    pids = []
    with Worker(Limits(seconds=60, processes=6)) as w:
        out = w.run("sandbox_jobs:fork_sleepers", {"n": 30},
                    on_progress=lambda pid: pids.append(pid))
        assert not out.ok and out.kind == "processes" and "more than 6" in out.error
        # The watchdog samples every poll (50 ms): the job may fork all 30 before it looks.
        assert len(pids) >= 6 and all(_dead(p) for p in pids)
        assert w.run("sandbox_jobs:echo", {"value": 1}).value["value"] == 1


def test_a_process_that_left_the_jobs_session_dies_with_the_worker():
    with Worker() as w:
        out = w.run("sandbox_jobs:daemon", {})
        assert out.ok and not _dead(out.value)
    assert _dead(out.value)


def test_the_real_gridworld_job_trains_and_fills_the_compile_cache_inside_the_namespace(
        easy, tmp_path):
    from conftest import TINY
    from limen.core.task import worker_env

    cache = tmp_path / "xla"
    kwargs = dict(task=easy.name, observation=easy.default_observation,
                  reward=easy.default_reward, budget={**TINY, "seeds": 1}, ppo={}, seed=0)
    with Worker(Limits(600, 4000), env=worker_env(easy, {"JAX_COMPILATION_CACHE_DIR": str(cache)})
                ) as w:
        out = w.run("limen.jobs.evaluate:evaluate_job", kwargs)
        net = w.isolation["network"]
    assert out.ok and out.value["ok"], out.error or out.value.get("error")
    assert 0.0 <= out.value["fitness"] <= 1.0
    assert any(cache.iterdir())  # XLA wrote its cache entries from inside the worker
    if _kernel_gives_a_network_namespace():
        assert net.startswith("none"), net


REFUSED = """
import os, sys
sys.path.insert(0, sys.argv[1])
from limen.safety import isolation
def refuse(flags):
    raise PermissionError(1, "Operation not permitted")
isolation._unshare = refuse
os.geteuid = lambda: int(sys.argv[2])
print(isolation.leave_network())
print(isolation.cap_tasks(8, own_user_namespace=False))
"""


@pytest.mark.parametrize("euid", [0, 1000])
def test_a_refused_namespace_is_reported_not_raised(euid):
    # In a fresh process: the non-root path forks a probe, unsafe once JAX runs threads here.
    run = subprocess.run([sys.executable, "-c", REFUSED, str(REPO), str(euid)],
                         capture_output=True, text=True, timeout=60)
    why, cap = run.stdout.splitlines()
    assert "Operation not permitted" in why and "unshare(CLONE_NEW" in why, run.stderr
    assert cap.startswith("no kernel cap")


PROBE = """
import os, sys, time
sys.path.insert(0, sys.argv[1])
from limen.safety import isolation
print(isolation.leave_network() or "isolated")
print(isolation.cap_tasks(4, True))
started = 0
try:
    for _ in range(10):
        if os.fork() == 0:
            time.sleep(1)
            os._exit(0)
        started += 1
except OSError as e:
    print("fork refused after", started)
"""


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv"),
                    reason="runs the probe as nobody, which needs root and setpriv")
def test_an_unprivileged_user_gets_the_namespaces_and_a_kernel_task_cap():
    python = "/usr/bin/python3" if os.access("/usr/bin/python3", os.X_OK) else sys.executable
    run = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                          python, "-c", PROBE, str(REPO)], capture_output=True, text=True,
                         timeout=60, cwd="/")
    if run.returncode != 0 and "Permission denied" in run.stderr:
        pytest.skip(f"nobody cannot run {python}: {run.stderr.strip()[-200:]}")
    lines = run.stdout.splitlines()
    if lines and lines[0] != "isolated":
        pytest.skip(f"this kernel refuses nobody a user namespace: {lines[0]}")
    assert lines == ["isolated", "RLIMIT_NPROC 4 tasks in the worker's own user namespace",
                     "fork refused after 3"], run.stdout + run.stderr


DRIVER = """
import sys
sys.path[:0] = [{repo!r}, {tests!r}]
from limen.safety.sandbox import Limits, Worker
w = Worker(Limits(seconds=120, processes=10))
w.run("sandbox_jobs:fork_sleepers", {{"n": 3}}, on_progress=lambda pid: print(pid, flush=True))
"""


def test_a_worker_and_its_jobs_processes_end_when_the_driver_is_killed():
    """SIGKILL leaves no cleanup to the driver: the worker must notice on its own, or it
    trains on to its time limit beside the resumed run's workers."""
    from limen.safety.isolation import descendants
    code = DRIVER.format(repo=str(REPO), tests=str(REPO / "tests"))
    driver = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        sleepers = [int(driver.stdout.readline()) for _ in range(3)]
        worker = [p for p in descendants(driver.pid) if p not in sleepers]
        assert len(worker) == 1 and not _dead(worker[0])
        driver.kill()
        driver.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not all(_dead(p) for p in worker + sleepers):
            time.sleep(0.05)
        assert all(_dead(p) for p in worker + sleepers)
    finally:
        driver.kill()
