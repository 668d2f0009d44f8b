"""Where a task's cascade gate belongs, from a run whose candidates all trained the full
budget (run it with the gate lifted: ``--cascade-steps`` = ``--full-steps``).

    python bench/cascade_gate.py RUN [--keep 0.5] [--margin 0.1] [--json OUT]

For every checkpoint and eval curve (success, episode length, error where the task
measures one) it gives the strictest threshold that still passes every candidate the
full budget ranks well (final success >= KEEP x the best's), how many of the others it
would have stopped, and the share of their training it would have saved. A gate that stops
a good candidate is no gate: the thresholds here never do, on this run. ``--margin M``
loosens each threshold by M of its value (a good candidate on fresh seeds lands a little
below its run's curve), so it stops fewer. ``Budget(cascade_steps=..., cascade_metric=...,
cascade_threshold=...)`` in the task file is where the chosen one goes. A gate passes
values at or above its threshold (at or below for error), so an episode-length gate only
means something where surviving is the goal (Go1), not where reaching a goal ends the
episode (gridworlds).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from limen.core.task import CASCADE_METRICS, LOWER_IS_BETTER, gate_passes  # noqa: E402


def full_runs(records: list[dict]) -> list[dict]:
    """Candidates that trained the whole budget (a gate can only be judged on those)."""
    return [r for r in records if r.get("ok") and r.get("stage") == "full" and r.get("curves")]


def gates(records: list[dict], keep: float = 0.5, margin: float = 0.0) -> list[dict]:
    runs = full_runs(records)
    if len(runs) < 2:
        raise ValueError(f"{len(runs)} candidates trained the full budget: a gate needs >= 2")
    final = np.array([r["fitness"] for r in runs])
    good = final >= keep * final.max() if final.max() > 0 else np.ones(len(runs), bool)
    checkpoints = min(len(r["curves"]) for r in runs)
    full_steps = runs[0]["curves"][-1]["steps"]
    rows = []
    for c in range(checkpoints - 1):  # the last checkpoint is the full budget itself
        steps = runs[0]["curves"][c]["steps"]
        for metric in CASCADE_METRICS:
            if any(metric not in r["curves"][c] for r in runs):
                continue  # a curve the task (or the run's version) does not measure
            value = np.array([np.mean(r["curves"][c][metric]) for r in runs])
            worst_good = value[good].max() if metric in LOWER_IS_BETTER else value[good].min()
            loosen = 1 + margin if metric in LOWER_IS_BETTER else 1 - margin
            threshold = float(worst_good * loosen)
            stopped = (~good) & ~gate_passes(value, metric, threshold)  # the cascade's own test
            rows.append({"steps": steps, "metric": metric, "threshold": threshold,
                         "good": int(good.sum()), "others": int((~good).sum()),
                         "stopped": int(stopped.sum()),
                         # training the stopped candidates would have skipped, of the run's
                         "saved": float(stopped.sum() * (1 - steps / full_steps) / len(runs))})
    return rows


def best_gate(rows: list[dict]) -> dict | None:
    useful = [r for r in rows if r["stopped"] > 0]
    return max(useful, key=lambda r: (r["saved"], -r["steps"])) if useful else None


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--keep", type=float, default=0.5,
                   help="a candidate ranks well if its final success >= KEEP x the best's")
    p.add_argument("--margin", type=float, default=0.0,
                   help="loosen each threshold by this fraction of its value (0.1: 10 %%)")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    if not 0 <= a.margin < 1:
        p.error("--margin must be in [0, 1)")
    from limen.core.store import RunStore

    records = RunStore(a.run).load()
    try:
        rows = gates(records, a.keep, a.margin)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{a.run}: {len(full_runs(records))} candidates at the full budget "
          f"({rows[0]['good']} rank well at keep {a.keep})")
    print("steps | metric | threshold passing every good one | others stopped | saved")
    for r in rows:
        print(f"{r['steps']:,} | {r['metric']} | {r['threshold']:.4g} | "
              f"{r['stopped']}/{r['others']} | {r['saved']:.0%}")
    pick = best_gate(rows)
    print("gate: " + (f"cascade_steps={pick['steps']}, cascade_metric={pick['metric']!r}, "
                      f"cascade_threshold={pick['threshold']:.4g} (saves {pick['saved']:.0%} "
                      "of this run's training)" if pick else
                      "none stops a candidate without stopping a good one on this run"))
    if a.json:
        Path(a.json).write_text(json.dumps({"rows": rows, "gate": pick}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
