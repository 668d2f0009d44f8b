"""The run directory: everything an evolution run knows, written as it happens.

    run.json            settings of the run (task, mutator, seed, budget), atomic
    candidates.jsonl    one line per finished candidate, appended and fsynced
    code/<id>.py        each candidate's interface, written before it is evaluated
    best_interface.py   the best interface so far, a standalone importable file
    llm/<id>.json       an LLM mutation's prompt and reply (what ``replay`` reads)
    pending/<id>.json   a proposed candidate not finished yet, and (--fitness robust) its
                        1x result while its 2x trains: a resumed run takes it up, neither
                        asking the mutator again (an LLM call paid for) nor training it again
    pending/<id>.train/ its training's latest checkpoint (limen/training/checkpoint.py): a
                        resumed run goes on from the chunk it had reached

A line is the unit of durability: a process killed mid-write leaves at most one
torn last line, which :meth:`RunStore.load` drops (and truncates) on resume.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path


def atomic_write(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class RunStore:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.log = self.root / "candidates.jsonl"
        self.torn_lines = 0

    def exists(self) -> bool:
        return (self.root / "run.json").is_file()

    def create(self, settings: dict) -> None:
        (self.root / "code").mkdir(parents=True, exist_ok=True)
        atomic_write(self.root / "run.json", json.dumps(settings, indent=2) + "\n")
        self.log.touch()

    def settings(self) -> dict:
        return json.loads((self.root / "run.json").read_text())

    def load(self) -> list[dict]:
        """Finished candidates in order; a torn last line is dropped and cut off."""
        if not self.log.exists():
            return []
        data = self.log.read_bytes()
        records, good_end = [], 0
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break
            good_end += len(line)
        if good_end < len(data):
            self.torn_lines = 1
            with open(self.log, "r+b") as f:
                f.truncate(good_end)
                os.fsync(f.fileno())
        return records

    def append(self, record: dict) -> None:
        line = json.dumps(record, separators=(",", ":")) + "\n"
        with open(self.log, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def write_code(self, cid: str, text: str) -> Path:
        path = self.root / "code" / f"{cid}.py"
        atomic_write(path, text)
        return path

    def write_best(self, text: str) -> Path:
        path = self.root / "best_interface.py"
        atomic_write(path, text)
        return path

    def write_transcript(self, cid: str, transcript: dict) -> Path:
        (self.root / "llm").mkdir(exist_ok=True)
        path = self.root / "llm" / f"{cid}.json"
        atomic_write(path, json.dumps(transcript, indent=1) + "\n")
        return path

    def write_pending(self, cid: str, data: dict) -> None:
        (self.root / "pending").mkdir(exist_ok=True)
        atomic_write(self.root / "pending" / f"{cid}.json", json.dumps(data) + "\n")

    def pending(self, cid: str) -> dict | None:
        """What ``write_pending`` kept of ``cid``; None if nothing (or a torn write)."""
        try:
            return json.loads((self.root / "pending" / f"{cid}.json").read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def checkpoint_dir(self, cid: str) -> Path:
        """Where ``cid``'s training keeps its checkpoint until it is finished."""
        return self.root / "pending" / f"{cid}.train"

    def clear_pending(self, cid: str) -> None:
        (self.root / "pending" / f"{cid}.json").unlink(missing_ok=True)
        shutil.rmtree(self.checkpoint_dir(cid), ignore_errors=True)
