"""limen report on a real tiny run: a page headless Chromium opens cleanly, stating the
archive's best success."""

import re
import subprocess
import sys

from browser import open_page
from conftest import TINY
from test_evolve import SYNTAX, Scripted

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.core.store import RunStore
from limen.evolution.runs import load_run


def test_report_of_a_tiny_run_opens_without_console_errors(tmp_path):
    run = tmp_path / "tiny"
    Evolution(Settings(task="gridworld-easy", iterations=1, budget=TINY, seconds=300),
              RunStore(run), mutator=Scripted([SYNTAX])).run()
    page = tmp_path / "report.html"
    r = subprocess.run([sys.executable, "-m", "limen.cli", "report", str(run), "--out",
                        str(page)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    text = page.read_text()
    assert "<script src" not in text and "<link" not in text  # self-contained
    assert text.count("data:image/png;base64,") >= 5

    dom, console = open_page(page)
    assert console == []
    stated = re.search(r'<b class="best" data-run="tiny">([0-9.]+)</b>', dom).group(1)
    assert stated == f"{load_run(run)['archive'].stats()['best']:.3f}"
    assert "<td>2</td><td>1</td>" in dom  # two candidates, one failed (at syntax)
    assert "none of the 1 full-budget candidates" in dom

    # The check can fail: a script error and a figure that does not decode are both seen.
    broken = tmp_path / "broken.html"
    broken.write_text(text.replace("data:image/png;base64,", "data:image/png;base64,AAAA", 1)
                      .replace("</body>", "<script>noSuchFunction();</script></body>"))
    _, console = open_page(broken)
    assert any("noSuchFunction is not defined" in m for m in console), console
    assert any("figure failed" in m for m in console), console


def test_report_refuses_a_directory_without_a_run(tmp_path):
    r = subprocess.run([sys.executable, "-m", "limen.cli", "report", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "no run at" in r.stderr


def test_report_flags_a_collapse_diffs_the_best_and_escapes_code(tmp_path):
    from test_hacking import COLLAPSE, STEADY

    from limen.report.page import build
    from limen.core.store import RunStore

    store = RunStore(tmp_path / "run")
    store.create({"task": "gridworld-easy", "mutator": "scripted", "seed": 0})
    base = {"ok": True, "stage": "full", "obs_dim": 6, "reward_nodes": 9, "seconds": 3.0,
            "observation": "def get_observation(state):\n    return 1\n", "meta": {}}
    store.append({**base, "id": "c0000", "iteration": 0, "parent": None, "fitness": 0.0,
                  "per_seed": [0.0, 0.0], "curves": COLLAPSE, "reward": "R = 0\n"})
    store.append({**base, "id": "c0001", "iteration": 1, "parent": "c0000", "fitness": 0.95,
                  "per_seed": [0.95, 0.95], "curves": STEADY, "reward_nodes": 50,
                  "fitness_final": 0.95, "fitness_2x": 0.95, "curves_2x": STEADY + STEADY,
                  "reward": "R = '</pre><script>alert(1)</script>'\n",
                  "meta": {"llm": {"cost_usd": 0.01}}})
    store.append({"id": "c0002", "iteration": 2, "parent": "c0001", "ok": False,
                  "stage": "jit", "error": "TracerBoolConversionError", "observation": "",
                  "reward": ""})
    page = build([tmp_path / "run"])
    assert "1 of 2 full-budget candidates collapsed" in page
    assert "c0000</td><td>0.000</td>" in page and "peaked at 1.00 (3,000 steps)" in page
    assert "Diff against its parent c0000" in page
    assert '<span class="add">+R = &#x27;&lt;/pre&gt;&lt;script&gt;' in page
    assert "<script>alert" not in page  # generated code never becomes markup
    assert '<b class="best" data-run="run">0.950</b>' in page
    assert "final 0.950, at 2x the budget 0.950" in page
    assert page.count('alt="run learning curves') == 2  # 1x, and the robust 2x
    assert "$0.0100" in page
    shown = subprocess.run([sys.executable, "-m", "limen.cli", "show", str(tmp_path / "run")],
                           capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert "success collapsed c0000: mean success peaked at 1.00" in shown.stdout
    assert "collapsed" in shown.stdout.split("c0000", 1)[1].split("\n", 1)[0]  # its row


def test_learning_curves_plot_the_error_beside_success_where_it_was_measured():
    from limen.report import figures

    curve = lambda n, err: {"steps": n, "eval_success": [0.0, 0.5],  # noqa: E731
                            "train_return": [1.0, 2.0], **err}
    gridworld = {"curves": [curve(1, {}), curve(2, {})]}
    panda = {"curves": [curve(1, {"eval_error": [0.2, 0.1]}),
                        curve(2, {"eval_error": [0.05, 0.01]})]}
    labels = lambda fig: sorted(a.get_ylabel() for a in fig.axes)  # noqa: E731
    assert labels(figures.learning_curves_figure(gridworld)) == [
        "eval success", "training return (mean, dashed)"]
    fig = figures.learning_curves_figure(panda)
    assert "eval error (task's unit)" in labels(fig)
    err_ax = next(a for a in fig.axes if a.get_ylabel().startswith("eval error"))
    assert err_ax.get_yscale() == "log" and len(err_ax.lines) == 2
    assert list(err_ax.lines[1].get_ydata()) == [0.1, 0.01]
    assert figures.learning_curves(panda)  # renders
