"""Packs a run folder for the trip back from a device call, also while its evolution runs.

    python bench/pack_run.py RUN OUTDIR [--ckpt-mb 30] [--policies 2]

Writes OUTDIR/run-<name>.tgz (the run without its checkpoints, with the policies of the
best ``--policies`` candidates only: a call brings back 16 MiB a file) and, for each
training in flight (``pending/<id>.train/``), OUTDIR/ckpt-<id>.tgz, furthest first, while
they total under ``--ckpt-mb`` (the next call carries them back: 64 MiB for the whole
tree). Unpack each here with ``tar xzf FILE -C results/runs``.

A live run keeps writing while this reads, so nothing is tarred in place: the run's files
are copied first (``RunStore.load`` cuts a torn last line of candidates.jsonl off the
copy, as a resume would), and a checkpoint is taken as its ``meta.json`` and the npz that it names,
read again if a newer save replaced the npz in between.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tarfile
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from limen.core.store import RunStore  # noqa: E402  (no JAX: safe on any python3)


def best_ids(recs: list[dict], n: int) -> set[str]:
    ok = sorted((r for r in recs if r.get("ok")), key=lambda r: -(r.get("fitness") or 0.0))
    return {r["id"] for r in ok[:n]}


def copy_run(run: Path, dst: Path) -> None:
    """The run without checkpoints, policies or temporary files."""
    def skip(folder, names):
        out = {n for n in names if n.endswith(".train") or n.startswith(".")}
        return out | ({"policies"} if Path(folder) == run else set())

    shutil.copytree(run, dst, ignore=skip)


def copy_checkpoint(train: Path, dst: Path, tries: int = 3) -> dict | None:
    """meta.json and the npz it names, as one consistent pair; None if it kept moving."""
    for _ in range(tries):
        try:
            meta_text = (train / "meta.json").read_text()
            meta = json.loads(meta_text)
            dst.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(train / meta["npz"], dst / meta["npz"])
        except (OSError, ValueError, KeyError):
            shutil.rmtree(dst, ignore_errors=True)
            continue
        (dst / "meta.json").write_text(meta_text)
        return meta
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--ckpt-mb", type=float, default=30.0)
    ap.add_argument("--policies", type=int, default=2)
    a = ap.parse_args(argv)
    run, name = a.run, a.run.name
    if not (run / "run.json").exists():
        print(f"error: {run} holds no run (no run.json)", file=sys.stderr)
        return 1
    a.outdir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / name
        copy_run(run, stage)
        recs = RunStore(stage).load()  # the copy's, its torn line cut: what the archive holds
        for cid in best_ids(recs, a.policies):
            if (run / "policies" / cid).is_dir():
                shutil.copytree(run / "policies" / cid, stage / "policies" / cid)
        archive = a.outdir / f"run-{name}.tgz"
        with tarfile.open(archive, "w:gz") as t:
            t.add(stage, arcname=name)
        print(f"packed {len(recs)} candidates into {archive} ({archive.stat().st_size} bytes)")
        trains = []
        for train in sorted((run / "pending").glob("*.train")):
            cid = train.name[: -len(".train")]
            dst = Path(tmp) / "ckpt" / cid / name / "pending" / train.name
            meta = copy_checkpoint(train, dst)
            if meta is None:
                print(f"left out {cid}'s checkpoint: unreadable or still being written")
                continue
            size = sum(p.stat().st_size for p in dst.iterdir())
            trains.append((int(meta["chunk"]), cid, size, dst))
        used, cap = 0, a.ckpt_mb * 1024 * 1024
        for chunk, cid, size, dst in sorted(trains, reverse=True):
            if used + size > cap:
                print(f"left out {cid}'s checkpoint ({size} bytes): over --ckpt-mb")
                continue
            used += size
            out = a.outdir / f"ckpt-{cid}.tgz"
            with tarfile.open(out, "w:gz") as t:
                t.add(dst, arcname=f"{name}/pending/{dst.name}")
            print(f"packed {cid}'s training at chunk {chunk} into {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
