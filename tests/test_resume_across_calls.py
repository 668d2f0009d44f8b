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


def test_pack_run_takes_a_live_run_as_it_stands(tmp_path):
    """bench/pack_run.py (each device call's pack, also while the evolution runs): the run
    without checkpoints and with the best two policies only; each checkpoint as its
    meta.json and the npz that names, unpacked here into one that loads; a checkpoint
    whose npz is gone (replaced mid-pack) left out, and the cap kept."""
    import numpy as np

    from limen.training import checkpoint

    run = tmp_path / "live"
    (run / "pending").mkdir(parents=True)
    (run / "run.json").write_text("{}")
    recs = [{"id": f"c000{i}", "ok": True, "fitness": f} for i, f in enumerate([0.2, 0.9, 0.5])]
    (run / "candidates.jsonl").write_text(
        "".join(json.dumps(r) + "\n" for r in recs) + '{"id": "c0003", "ok"')  # torn line
    for r in recs:
        (run / "policies" / r["id"]).mkdir(parents=True)
        (run / "policies" / r["id"] / "policy.npz").write_bytes(b"x")

    def train(cid, chunk, npz_there=True, size=1000):
        d = run / "pending" / f"{cid}.train"
        d.mkdir()
        name = f"learner-{chunk:04d}.npz"
        if npz_there:
            np.savez(d / name, np.arange(size, dtype=np.float32))
        np.savez(d / f"learner-{chunk - 1:04d}.npz", np.zeros(3))  # an older one, not named
        (d / ".learner-9999.npz.tmp").write_bytes(b"half")  # a save under way
        (d / "meta.json").write_text(json.dumps({"fingerprint": "f" + cid, "chunk": chunk,
                                                 "npz": name, "run_s": 1.0, "curves": []}))

    train("c0004", 6)
    train("c0005", 8, size=300_000)  # 1.2 MB: over the cap once c0004 is in
    train("c0006", 9, npz_there=False)  # its npz replaced between the two reads
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "pack_run.py"), str(run), str(out),
                        "--ckpt-mb", "1.2"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "left out c0006's checkpoint: unreadable" in r.stdout, r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["ckpt-c0004.tgz", "ckpt-c0005.tgz",
                                                      "run-live.tgz"]
    with tarfile.open(out / "run-live.tgz") as t:
        names = t.getnames()
    assert {"live/policies/c0001/policy.npz", "live/policies/c0002/policy.npz"} <= set(names)
    assert not [n for n in names if "c0000" in n or ".train" in n or ".tmp" in n], names
    back = tmp_path / "back"
    for cid in ("c0004", "c0005"):
        with tarfile.open(out / f"ckpt-{cid}.tgz") as t:
            assert sorted(Path(n).name for n in t.getnames() if n.endswith((".json", ".npz"))) \
                == ["learner-%04d.npz" % {"c0004": 6, "c0005": 8}[cid], "meta.json"]
            t.extractall(back, filter="data")
        saved, why = checkpoint.load(back / "live" / "pending" / f"{cid}.train", "f" + cid)
        assert why is None and saved.chunk == {"c0004": 6, "c0005": 8}[cid]
    assert "packed 3 candidates" in r.stdout  # the torn line is not one
    # the cap: the furthest first, each one that still fits
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "pack_run.py"), str(run),
                        str(tmp_path / "capped"), "--ckpt-mb", "1.0"], capture_output=True,
                       text=True, timeout=60)
    assert "left out c0005's checkpoint (1200" in r.stdout, r.stdout
    assert "packed c0004's training at chunk 6" in r.stdout, r.stdout


def test_out_fit_makes_two_leases_come_back_whole(tmp_path):
    """bench/out_fit.sh: each folder of $OUT one tar in parts under the 16 MiB a file may
    have, loose files kept; the parts put back together give the folder byte for byte."""
    out = tmp_path / "out"
    big = os.urandom(20 * 1024 * 1024)  # a checkpoint pair the size the panda one had
    (out / "panda").mkdir(parents=True)
    (out / "panda" / "ckpt-c0004.tgz").write_bytes(big)
    (out / "panda" / "lease.log").write_text("packed 4 candidates\n")
    (out / "go1").mkdir()
    (out / "go1" / "run-go1.tgz").write_bytes(b"run")
    (out / "device.txt").write_text("NVIDIA H100 80GB HBM3\n")
    script = ROOT / "bench" / "out_fit.sh"
    r = subprocess.run(["bash", str(script), str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["device.txt", "go1.tar.part-00", "panda.tar.part-00", "panda.tar.part-01"]
    assert all(p.stat().st_size <= 16 * 1024 * 1024 for p in out.iterdir())
    back = tmp_path / "back"
    back.mkdir()
    for d in ("panda", "go1"):
        parts = sorted(out.glob(f"{d}.tar.part-*"))
        subprocess.run(f"cat {' '.join(map(str, parts))} | tar xf - -C {back}", shell=True,
                       check=True)
    assert (back / "panda" / "ckpt-c0004.tgz").read_bytes() == big
    assert (back / "go1" / "run-go1.tgz").read_bytes() == b"run"
    # more files than come back: said, with a failing exit, not found out afterwards
    for i in range(8):
        (out / f"extra-{i}.txt").write_text("x")
    r = subprocess.run(["bash", str(script), str(out)], capture_output=True, text=True)
    assert r.returncode == 1 and "over 8 files" in r.stderr
