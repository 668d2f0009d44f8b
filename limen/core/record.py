"""What code reads from a run's records (the lines of ``candidates.jsonl``).

Records stay plain dicts, on disk and in memory; these accessors are the one place that
knows where a value lives in one, and what a missing key means (older runs lack some).
"""

from __future__ import annotations

from typing import Iterable


def cost(record: dict) -> float:
    """The USD an LLM mutator spent proposing ``record`` (0 for the others)."""
    llm = (record.get("meta") or {}).get("llm") or {}
    return float(llm.get("cost_usd") or 0.0)


def total_cost(records: Iterable[dict]) -> float:
    return sum(cost(r) for r in records)


def is_elite(record: dict) -> bool:
    """Whether ``record`` trained and can enter the archive (it has a cell there)."""
    return bool(record.get("ok")) and record.get("obs_dim") is not None


def best_elite(records: Iterable[dict]) -> dict | None:
    """The elite of highest fitness, the earliest iteration on a tie; None if none."""
    elites = [r for r in records if is_elite(r)]
    return max(elites, key=lambda r: (r["fitness"], -r["iteration"])) if elites else None


def trained_default(records: Iterable[dict]) -> dict | None:
    """The task's default interface (iteration 0) if it trained, else None."""
    return next((r for r in records if r["iteration"] == 0 and r.get("ok")), None)
