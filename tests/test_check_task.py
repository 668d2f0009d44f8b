"""``limen check-task``: the shipped tasks pass, and a task file with broken offline hints
fails naming every broken hint and field, before any run would have drawn them."""

import json
import subprocess
import sys

import pytest

from limen.task_tools.check import check_task
from limen.cli import main


def shipped_gridworlds() -> list[str]:
    """Every gridworld task file under tasks/ (cheap to check on a CPU, unlike MJX tasks)."""
    from limen.core.task import list_tasks
    return sorted(name for name in list_tasks() if name.startswith("gridworld-"))


# MuJoCo-style hints over the gridworld's own state (the MuJoCo gene library renders any
# expression over `state`), so the broken file costs a gridworld's compile, not MJX's.
BROKEN = '''
import dataclasses

from limen_tasks.gridworld_easy import TASK as _easy

HINTS = {
    "features": {
        "pos": (2, "state.agent.position / 8.0"),
        "raises": (1, "state.agent.no_such_field"),
        "wrong_size": (3, "state.agent.position / 8.0"),
    },
    "terms": {
        "alive": (1.0, "1.0 + 0.0 * next_state.step_num"),
        "nan": (1.0, "jnp.log(-1.0 - next_state.step_num)"),
        "progress": (1.0, {"potential": "-s.step_num / 80.0"}),
        "bad_weight": ("heavy", "0.0 * next_state.step_num"),
    },
    "default": {"obs": ["pos"], "reward": {"alive": 1.0}},  # not the task's default φ/R
    "gamma": 0.5,  # PPO trains gridworld-easy with 0.99
}
TASK = dataclasses.replace(_easy, name="broken-hints", family="mujoco", offline=HINTS)
'''

# (section, hint, field) of every broken hint in BROKEN
BROKEN_FIELDS = {("features", "raises", "expression"), ("features", "wrong_size", "size"),
                 ("terms", "nan", "expression"), ("terms", "bad_weight", "weight"),
                 ("genome", "default", "obs"), ("genome", "default", "reward"),
                 ("gamma", "gamma", "gamma")}


def limen(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "limen.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("name", shipped_gridworlds())
def test_the_shipped_gridworlds_pass(name, capsys):
    assert main(["check-task", name]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1].startswith("PASS")
    for row in ("states sampled", "default φ/R", "features", "terms", "default genome",
                "gamma", "success contract"):
        assert row in out
    assert " 0 broken" in out and "FAIL" not in out


def test_a_file_with_broken_hints_fails_naming_each_hint_and_field(tmp_path):
    f = tmp_path / "broken_task.py"
    f.write_text(BROKEN)
    r = limen("check-task", str(f))
    assert r.returncode == 1, r.stdout + r.stderr
    for section, hint, field in BROKEN_FIELDS:
        assert f"FAIL {section}.{hint} [{field}]" in r.stdout, (hint, field, r.stdout)
    assert "features          FAIL 1 ok / 2 broken (raises, wrong_size)" in r.stdout
    assert "terms             FAIL 2 ok / 2 broken (bad_weight, nan)" in r.stdout
    assert "no_such_field" in r.stdout and "declared 3 values, renders 2" in r.stdout
    assert "NaN" in r.stdout and "discount with 0.5 (hints 0.5), PPO with 0.99" in r.stdout
    assert r.stdout.splitlines()[-1].startswith("FAIL: 7 problem(s)")


def test_the_report_is_structured_and_raises_nothing_for_bad_hints(tmp_path, capsys):
    f = tmp_path / "broken_task.py"
    f.write_text(BROKEN.replace('"gamma": 0.5,', ""))  # potential terms, no gamma at all
    report = check_task(str(f))
    failed = {(x.section, x.name, x.field) for x in report.failures}
    assert failed == BROKEN_FIELDS
    gamma = [x for x in report.failures if x.section == "gamma"][0]
    assert "progress" in gamma.detail and '"gamma": 0.99' in gamma.detail
    ok = {(x.section, x.name) for x in report.findings if x.status == "ok"}
    assert {("features", "pos"), ("terms", "alive"), ("terms", "progress"),
            ("default", "default"), ("success", "success")} <= ok
    assert main(["check-task", str(f), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["passed"] is False and data["task"] == "broken-hints"
    assert {(x["section"], x["name"], x["field"]) for x in data["findings"]
            if x["status"] == "fail"} == BROKEN_FIELDS


def test_a_file_that_does_not_load_exits_2(tmp_path, capsys):
    raising = tmp_path / "raising_task.py"
    raising.write_text("raise RuntimeError('the model file is missing')\n")
    empty = tmp_path / "empty_task.py"
    empty.write_text("X = 1\n")
    for path, said in ((raising, "the model file is missing"), (empty, "defines no TASK"),
                       (tmp_path / "absent.py", "task file not found")):
        assert main(["check-task", str(path)]) == 2
        assert said in capsys.readouterr().err
        assert main(["tasks", str(path)]) == 2
        assert said in capsys.readouterr().err


def test_tasks_shows_a_task_given_as_a_file(tmp_path, capsys):
    f = tmp_path / "my_task.py"
    f.write_text("from limen_tasks.gridworld_easy import TASK as _easy\n"
                 "import dataclasses\nTASK = dataclasses.replace(_easy, name='my-task')\n")
    assert main(["tasks", str(f)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("my-task: Pick up the blue pyramid")
    assert "family xland; 6 discrete actions; 80 steps" in out
    assert "workers per GPU 8" in out and f"limen check-task {f}" in out


def test_a_mujoco_task_passes(capsys):
    # One MuJoCo task only, the small reacher: sampling go1-push or panda-track states
    # compiles an MJX rollout for minutes on 2 cores (panda-track: 8.5 min, and passes).
    pytest.importorskip("mujoco.mjx")
    assert main(["check-task", "reacher-reach"]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert "features          ok" in out and "terms             ok" in out
    assert "obs matches the default interface; reward matches" in out
    assert "= PPO discount" in out


def test_the_success_path_catches_a_success_test_that_never_fires(tmp_path):
    """The MuJoCo template gives success_states: its success path passes. The same file
    with the success test inverted fails at the success path; without success_states, a
    success that never fired on the sampled steps is said."""
    pytest.importorskip("mujoco")
    from limen.task_tools.new_task import write_task

    right = write_task("arm-reach", "mujoco", None, str(tmp_path / "right.py"))
    text = right.read_text()
    inverted = text.replace("step_success=lambda metric_sum, length, last: last[1] >= 1",
                            "step_success=lambda metric_sum, length, last: last[1] < 0")
    assert inverted != text
    (tmp_path / "inverted.py").write_text(inverted)
    unreachable = inverted.replace(
        "    return dataclasses.replace(task, success_states=success_states(task.reset))",
        "    return task")
    (tmp_path / "unreachable.py").write_text(unreachable)

    def path_finding(name):
        report = check_task(str(tmp_path / name))
        found = [f for f in report.of("success") if f.name == "success path"]
        return report, found

    report, found = path_finding("right.py")
    assert report.passed and [f.status for f in found] == ["ok", "ok"]
    assert "success holds one step from each of 8" in found[0].detail
    report, found = path_finding("inverted.py")
    assert not report.passed and found[0].status == "fail"
    assert "success held after 0 of 8 steps" in found[0].detail
    report, found = path_finding("unreachable.py")
    assert found[0].status == "note" and "never fired" in found[0].detail
