"""limen ablate at a tiny budget: every configuration's run, re-training on fresh seeds,
the table and chart; a killed ablation resumes without redoing finished work."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import TINY

from limen.studies.ablate import CONFIGS, Ablation
from limen.core.settings import Settings
from limen.mutators import Proposal
from limen.safety.program import Interface


class Default:
    """Proposes the default interface (one compiled graph for the whole test); raises
    KeyboardInterrupt, as a kill would, at proposal number ``stop_at``."""

    name = "default-again"

    def __init__(self, counter, stop_at=None):
        self.counter, self.stop_at = counter, stop_at

    def propose(self, ctx):
        self.counter.append(ctx.iteration)
        if len(self.counter) == self.stop_at:
            raise KeyboardInterrupt
        t = ctx.task
        return Proposal(Interface(t.default_observation, t.default_reward), "again", {})


def lines(path):
    return path.read_text().splitlines()


def test_ablation_writes_its_table_and_resumes(tmp_path):
    folder = tmp_path / "ab"
    base = Settings(task="gridworld-easy", iterations=1, budget=TINY, seconds=300)
    first = []
    with pytest.raises(KeyboardInterrupt):  # reward, obs, then killed in joint's mutation
        Ablation(folder, base, CONFIGS, iid_n=1, retrain_seeds=2).run(
            mutator_for=lambda c: Default(first, stop_at=3))
    assert first == [1, 1, 1]
    done = {c: lines(folder / c / "candidates.jsonl") for c in ("default", "reward", "obs")}
    assert [len(v) for v in done.values()] == [1, 2, 2]
    assert len(lines(folder / "joint" / "candidates.jsonl")) == 1  # its c0000 only
    retrained = {c: (folder / "retrain" / f"{c}.json").read_text() for c in done}
    assert not (folder / "retrain" / "joint.json").exists()

    second = []
    data = Ablation(folder).run(mutator_for=lambda c: Default(second))
    assert second == [1, 1]  # joint's and iid's one mutation each: nothing redone
    for c, before in done.items():
        assert lines(folder / c / "candidates.jsonl") == before
        assert (folder / "retrain" / f"{c}.json").read_text() == retrained[c]
    default = json.loads(done["default"][0])
    for c in CONFIGS[1:]:  # iteration 0 trained once, copied into the other runs
        first = json.loads(lines(folder / c / "candidates.jsonl")[0])
        assert first["copied_from"] == "default/c0000"
        assert first["per_seed"] == default["per_seed"] and (folder / c / "code/c0000.py").is_file()
    assert "copied_from" not in default
    assert json.loads((folder / "iid" / "run.json").read_text())["iid"] is True
    assert json.loads((folder / "obs" / "run.json").read_text())["evolve"] == "obs"

    assert [r["config"] for r in data["rows"]] == list(CONFIGS)
    for r in data["rows"]:
        assert len(r["per_seed"]) == 2 and r["mean"] == pytest.approx(np.mean(r["per_seed"]))
        assert r["std"] == pytest.approx(np.std(r["per_seed"]))
        again = json.loads((folder / "retrain" / f"{r['config']}.json").read_text())
        assert again["seed"] == 1000 and again["result"]["steps_per_seed"] == TINY["full_steps"]
    assert json.loads((folder / "ablation.json").read_text()) == json.loads(json.dumps(data))
    table = (folder / "ablation.md").read_text()
    assert "| joint |" in table and "re-trained mean ± std" in table
    assert (folder / "ablation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # The command line: a finished ablation resumes with nothing to do; the report shows it.
    r = subprocess.run([sys.executable, "-m", "limen.cli", "ablate", "--out", str(folder),
                        "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "| iid |" in r.stdout and "resuming: 2 of 2 candidates" in r.stdout
    page = tmp_path / "page.html"
    r = subprocess.run([sys.executable, "-m", "limen.cli", "report", str(folder), "--out",
                        str(page)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    html = page.read_text()
    assert "<h2>Ablation</h2>" in html and 'alt="ablation chart"' in html
    assert all(f"<h2>Run {c}</h2>" in html for c in CONFIGS)


def test_ablation_refuses_bad_settings_before_running(tmp_path):
    base = Settings(task="gridworld-easy", iterations=1, budget=TINY)
    with pytest.raises(ValueError, match="unknown configuration 'nope'"):
        Ablation(tmp_path / "x", base, ["joint", "nope"])
    with pytest.raises(ValueError, match="no ablation at"):
        Ablation(tmp_path / "missing")
    r = subprocess.run([sys.executable, "-m", "limen.cli", "ablate", "--out",
                        str(tmp_path / "y"), "--retrain-seeds", "0"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "at least 1 seed" in r.stdout
    assert not (tmp_path / "y").exists()
