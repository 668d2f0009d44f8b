"""Compare two run directories candidate by candidate: the fitness values a refactor must
keep. Exit 1 on any difference.

    python bench/compare_runs.py runs/before runs/after            # same candidates, in order
    python bench/compare_runs.py runs/before-k2 runs/after-k2 --by-code

``--by-code`` is for parallel runs (``--workers 2``), which are not replayable candidate for
candidate: which parent a proposal sees depends on timing, so candidates are matched by
their code (observation and reward) and each match must score the same, bit for bit.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

FIELDS = ("ok", "stage", "fitness", "per_seed", "obs_dim", "reward_nodes")


def load(run: Path) -> list[dict]:
    lines = (run / "candidates.jsonl").read_text().splitlines()
    return sorted((json.loads(x) for x in lines if x.strip()), key=lambda r: r["iteration"])


def scored(r: dict) -> dict:
    return {k: r.get(k) for k in FIELDS}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--by-code", action="store_true",
                   help="match candidates by their code, not their iteration (parallel runs)")
    a = p.parse_args(argv)
    before, after = load(a.before), load(a.after)
    key = (lambda r: (r["observation"], r["reward"])) if a.by_code else \
        (lambda r: r["iteration"])
    theirs = {key(r): r for r in after}
    same = differ = 0
    for r in before:
        other = theirs.get(key(r))
        if other is None:
            continue
        if scored(r) == scored(other):
            same += 1
        else:
            differ += 1
            print(f"{r['id']} vs {other['id']}: {scored(r)} != {scored(other)}")
    unmatched = len(before) - same - differ
    print(f"{same} candidates score the same, {differ} differ, {unmatched} of {len(before)} "
          f"in {a.before} have no match in {a.after}")
    if not a.by_code and (unmatched or len(after) != len(before)):
        print("the runs hold different candidates")
        return 1
    return 1 if differ or not same else 0


if __name__ == "__main__":
    sys.exit(main())
