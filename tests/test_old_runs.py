"""The run directories committed under results/runs/ (written by earlier versions, some
mid-run, on GPUs) still load, resume and report: the layering moved every module that
reads them, and their files must not need to change."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from limen.core.settings import Settings
from limen.core.store import RunStore
from limen.evolution.runs import load_run

RUNS = sorted(p for p in (Path(__file__).resolve().parents[1] / "results" / "runs").iterdir()
              if (p / "run.json").is_file())


def lines(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "candidates.jsonl").read_text().splitlines() if x]


@pytest.mark.parametrize("run", RUNS, ids=[p.name for p in RUNS])
def test_an_old_run_loads_and_its_settings_resume(run, tmp_path):
    loaded = load_run(run)
    assert [r["id"] for r in loaded["records"]] == [r["id"] for r in lines(run)]
    assert loaded["best"] is not None and loaded["archive"].cells
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    s = Settings.resume(RunStore(copy), {"iterations": None, "observe": None, "ppo": None})
    assert (s.task, s.observe, s.iterations) == (loaded["settings"]["task"],
                                                 loaded["settings"].get("observe", "sim"),
                                                 loaded["settings"]["iterations"])
    with pytest.raises(ValueError, match="keeps its mode"):  # the rule the ROS node now keeps
        Settings.resume(RunStore(copy), {"observe": "sim" if s.observe == "robot" else "robot"})


def test_an_old_run_resumes_where_it_stopped_and_reports(tmp_path):
    """gridworld-hard (61 candidates of 31 iterations, an earlier layout's files): the
    evolution takes it up with nothing to redo but what it never finished, and the report
    page renders from it."""
    from limen.evolution.evolve import Evolution
    from limen.report.page import write_report

    run = next(p for p in RUNS if p.name == "gridworld-hard")
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    store = RunStore(copy)
    evo = Evolution(Settings.resume(store, {}), store)
    todo = evo.resume()
    done = {r["iteration"] for r in lines(run)}
    assert todo == [i for i in range(evo.s.iterations + 1) if i not in done]
    assert evo.best()["id"] == load_run(run)["best"]["id"]
    page = write_report([copy], tmp_path / "report.html").read_text()
    assert evo.best()["id"] in page and "gridworld-hard" in page
