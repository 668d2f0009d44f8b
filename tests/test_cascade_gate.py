"""bench/cascade_gate.py: where the cascade gate belongs, from full-budget learning curves."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from cascade_gate import best_gate, gates  # noqa: E402


def candidate(i, final, lengths, successes=None):
    successes = successes or [0.0] * len(lengths)
    curves = [{"steps": 1000 * (c + 1), "eval_length": [n, n], "eval_success": [s, s]}
              for c, (n, s) in enumerate(zip(lengths, successes))]
    return {"id": f"c{i:04d}", "iteration": i, "ok": True, "stage": "full", "fitness": final,
            "curves": curves}


# Success stays 0 until late for every candidate; survival time separates them early.
RUN = [candidate(0, 0.50, [150, 200, 300, 450]), candidate(1, 0.40, [140, 180, 250, 400]),
       candidate(2, 0.00, [100, 110, 120, 130]), candidate(3, 0.05, [145, 120, 130, 140]),
       {"id": "c0004", "ok": False, "stage": "policy", "fitness": 0.0}]


def test_the_gate_passes_every_good_candidate_and_stops_the_rest_early():
    rows = gates(RUN, keep=0.5)
    by = {(r["steps"], r["metric"]): r for r in rows}
    assert by[(1000, "eval_success")]["stopped"] == 0  # success says nothing yet
    assert by[(1000, "eval_length")] == {**by[(1000, "eval_length")], "threshold": 140.0,
                                         "stopped": 1, "good": 2, "others": 2}
    pick = best_gate(rows)
    assert (pick["steps"], pick["metric"], pick["threshold"]) == (2000, "eval_length", 180.0)
    assert pick["stopped"] == 2 and pick["saved"] == pytest.approx(2 * 0.5 / 4)
    assert (4000, "eval_length") not in by  # the last checkpoint is the budget itself


def test_the_command_reads_a_run_directory(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"task": "go1-push"}))
    (tmp_path / "candidates.jsonl").write_text("".join(json.dumps(r) + "\n" for r in RUN))
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "cascade_gate.py"), str(tmp_path),
                        "--json", str(tmp_path / "gate.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "cascade_steps=2000, cascade_metric='eval_length', cascade_threshold=180" in r.stdout
    assert json.loads((tmp_path / "gate.json").read_text())["gate"]["threshold"] == 180.0
    (tmp_path / "candidates.jsonl").write_text(json.dumps(RUN[0]) + "\n")
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "cascade_gate.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "1 candidates trained the full budget" in r.stderr


def test_an_error_curve_gates_at_or_below_the_worst_good_candidates_error():
    run = [candidate(i, final, [500] * 3) for i, final in enumerate([0.6, 0.5, 0.0, 0.1])]
    for r, errors in zip(run, ([0.05, 0.03, 0.01], [0.08, 0.04, 0.02],
                               [0.30, 0.20, 0.20], [0.07, 0.06, 0.05])):
        for c, e in zip(r["curves"], errors):
            c["eval_error"] = [e, e]
    by = {(r["steps"], r["metric"]): r for r in gates(run, keep=0.5)}
    assert by[(1000, "eval_error")]["threshold"] == 0.08  # the worse good one passes
    assert by[(1000, "eval_error")]["stopped"] == 1  # c0002; c0003 (0.07) is not above 0.08
    assert by[(2000, "eval_error")]["threshold"] == 0.04
    assert by[(2000, "eval_error")]["stopped"] == 2
    assert by[(2000, "eval_length")]["stopped"] == 0  # everyone survives: no signal
    assert best_gate(list(by.values()))["metric"] == "eval_error"
    del run[0]["curves"][0]["eval_error"]  # a run grown before the curve existed
    assert (1000, "eval_error") not in {(r["steps"], r["metric"]) for r in gates(run)}


def test_a_margin_loosens_the_threshold_in_the_metrics_own_direction():
    loose = {(r["steps"], r["metric"]): r for r in gates(RUN, keep=0.5, margin=0.4)}
    assert loose[(2000, "eval_length")]["threshold"] == pytest.approx(180.0 * 0.6)
    assert loose[(2000, "eval_length")]["stopped"] == 0  # 110 and 120 pass 108; not 180
    run = [candidate(i, final, [500] * 2) for i, final in enumerate([0.6, 0.0])]
    for r, e in zip(run, (0.04, 0.048)):
        r["curves"][0]["eval_error"] = [e, e]
    tight = {r["metric"]: r for r in gates(run)}["eval_error"]
    loose = {r["metric"]: r for r in gates(run, margin=0.25)}["eval_error"]
    assert (tight["threshold"], tight["stopped"]) == (0.04, 1)
    assert loose["threshold"] == pytest.approx(0.05) and loose["stopped"] == 0
