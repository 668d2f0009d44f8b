"""bench/device_evolve_resume.sh: a run packed into one archive per call, unpacked and
resumed by the next, stopped by a time limit mid-way; nothing repeated, nothing lost.
Same task, seed and budget as test_evolve's runs, so the XLA cache already holds them."""

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

from test_evolve import _tiny_flags

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "bench" / "device_evolve_resume.sh"
TASK = "gridworld-easy"


def call(tmp, name, iterations, seconds, previous="-", extra=()):
    """One 'device call': its own output folder and a fresh scratch run directory. It runs
    in ``tmp``: the script installs wheels it finds in its working directory (the device's
    carried ones), and the repository may hold some for the device."""
    out = tmp / name
    env = {**os.environ, "PYTHON": sys.executable, "LIMEN_RUN_DIR": str(tmp / "scratch" / "run")}
    r = subprocess.run(["bash", str(SCRIPT), str(out), TASK, str(iterations), str(seconds),
                        str(previous), *extra], cwd=tmp, env=env, capture_output=True,
                       text=True, timeout=seconds + 240)
    assert r.returncode == 0, r.stdout + r.stderr
    return out, r.stdout


def records(archive):
    with tarfile.open(archive) as tar:
        names = tar.getnames()
        log = tar.extractfile("run/candidates.jsonl").read().decode()
        calls = tar.extractfile("run/calls.md").read().decode().splitlines()
    return [json.loads(line) for line in log.splitlines()], names, calls


def test_pack_unpack_resume_repeats_and_loses_nothing(tmp_path):
    flags = [*_tiny_flags(), "--seconds", "300"]
    out1, _ = call(tmp_path, "call1", 0, 400, extra=flags)  # the default only
    files = sorted(p.name for p in out1.iterdir())
    assert files == [f"evolve-{TASK}.log", f"run-{TASK}.tgz", f"show-{TASK}.txt"]  # few files
    first, names, _ = records(out1 / f"run-{TASK}.tgz")
    assert [r["id"] for r in first] == ["c0000"] and "run/code/c0000.py" in names

    # A call stopped by its time limit early on: whatever finished is packed, nothing lost.
    out2, log2 = call(tmp_path, "call2", 1, 8, previous=out1 / f"run-{TASK}.tgz")
    assert "resuming 1 finished candidates" in log2
    second, _, _ = records(out2 / f"run-{TASK}.tgz")
    assert second[:1] == first and len(second) <= 2

    # The archive unpacked into a results folder (as committed under results/runs/), resumed.
    folder = tmp_path / "results" / TASK
    folder.mkdir(parents=True)
    with tarfile.open(out2 / f"run-{TASK}.tgz") as tar:
        tar.extractall(folder.parent, filter="data")
    (folder.parent / "run").rename(folder)
    out3, log3 = call(tmp_path, "call3", 1, 400, previous=folder)
    final, names, calls = records(out3 / f"run-{TASK}.tgz")
    ids = [r["id"] for r in final]
    assert ids == ["c0000", "c0001"], ids  # each exactly once, in order
    assert final[:len(second)] == second  # finished ones kept as they were
    assert {f"run/code/{i}.py" for i in ids} <= set(names) and "run/best_interface.py" in names
    assert all(r["ok"] for r in final) and "best success" in log3
    assert len(calls) == 3 and calls[0].endswith("candidates 0 -> 1")  # the run's call log


def test_bad_previous_is_refused(tmp_path):
    bogus = tmp_path / "bogus.tgz"
    bogus.write_text("not an archive")
    for prev in (bogus, tmp_path / "missing", tmp_path):
        r = subprocess.run(["bash", str(SCRIPT), str(tmp_path / "o"), TASK, "1", "5", str(prev)],
                           cwd=tmp_path, env={**os.environ, "PYTHON": sys.executable,
                                          "LIMEN_RUN_DIR": str(tmp_path / "scratch")},
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "error:" in r.stderr, (prev, r.stderr)


def test_xla_cache_travels_newest_first_under_the_cap(tmp_path):
    """bench/xla_cache.sh: the newest entries that fit, each with the atime file JAX's
    eviction reads, unpacked into the next machine's cache."""
    script = ROOT / "bench" / "xla_cache.sh"
    src = tmp_path / "a" / "xla"
    src.mkdir(parents=True)
    for i, key in enumerate(["old", "mid", "new", "noatime"]):
        (src / f"{key}-cache").write_bytes(os.urandom(400 * 1024))
        if key != "noatime":
            (src / f"{key}-atime").write_bytes(b"\0" * 8)
        os.utime(src / f"{key}-cache", (1000 + i, 1000 + i))
    (src / ".lockfile").write_bytes(b"")

    def sh(*args, cache):
        r = subprocess.run(["bash", str(script), *args], capture_output=True, text=True,
                           env={**os.environ, "LIMEN_CACHE": str(cache),
                                "PYTHON": sys.executable}, timeout=60)
        assert r.returncode == 0, r.stderr
        return r.stdout

    assert "packed 2 of 4" in sh("pack", str(tmp_path / "out"), "1", cache=tmp_path / "a")
    with tarfile.open(tmp_path / "out" / "xla-cache.tar") as tar:
        assert sorted(tar.getnames()) == ["mid-atime", "mid-cache", "new-atime", "new-cache"]
    assert "unpacked 2" in sh("unpack", str(tmp_path / "out" / "xla-cache.tar"),
                              cache=tmp_path / "b")
    assert (tmp_path / "b" / "xla" / "new-cache").read_bytes() == (src / "new-cache").read_bytes()
    r = subprocess.run(["bash", str(script), "unpack", str(tmp_path / "none.tar")],
                       env={**os.environ, "PYTHON": sys.executable}, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "no archive" in r.stderr
