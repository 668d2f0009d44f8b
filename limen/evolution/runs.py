"""A finished or running evolution read back whole: what ``limen show``, ``limen report``
and the HTML page read."""

from __future__ import annotations

import json
from pathlib import Path

from limen.core.archive import Archive
from limen.core.record import best_elite, is_elite
from limen.core.store import RunStore
from limen.training.hacking import annotate


def load_run(path: str | Path) -> dict:
    """A run's settings, its records (hacking annotated where older runs lack it), its
    archive and best elite: what ``limen show`` and ``limen report`` read."""
    store = RunStore(path)
    if not store.exists():
        raise ValueError(f"no run at {path} (no run.json)")
    records = [r if "hacking" in r else annotate(r) for r in store.load()]
    for r in records:  # limen transfer of a saved policy: its native success, beside MJX
        moved = Path(path) / "policies" / str(r.get("id")) / "transfer.json"
        if moved.is_file():
            try:
                r["transfer"] = json.loads(moved.read_text())
            except ValueError:
                pass  # a half-written file is no transfer
    archive = Archive()
    for r in records:
        if is_elite(r):
            archive.add(r)
    best = best_elite(archive.cells.values())
    return {"path": Path(path), "name": Path(path).name, "settings": store.settings(),
            "records": records, "archive": archive, "best": best}
