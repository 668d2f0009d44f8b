"""``limen new-task``: its templates pass ``limen check-task`` as written and evolve offline,
and docs/tasks.md's walkthroughs ("Your own task", "Your own MuJoCo task, with sensors")
run, command by command, as written."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import TINY

ROOT = Path(__file__).resolve().parents[1]
TINY_FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]


def limen(*args, cwd, timeout=600):
    return subprocess.run([sys.executable, "-m", "limen.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def walkthrough_commands(title: str = "Your own task") -> list[str]:
    """The shell lines of docs/tasks.md's section ``title``, in order."""
    text = (ROOT / "docs" / "tasks.md").read_text()
    section = text[text.index(f"## {title}\n"):]
    end = section.find("\n## ", 5)
    return re.findall(r"^    ((?:limen|python) .+)$", section[:end if end > 0 else None], re.M)


def run_walkthrough(lines, cwd):
    """Each line as the docs give it, in a fresh folder; a training line also gets the
    tests' tiny budget (and an evolution 2 iterations) appended (argparse: the last flag
    wins), so a walkthrough takes CI minutes, not the hours its budgets are for."""
    for line in lines:
        argv = shlex.split(line)
        if argv[0] == "python":
            cmd = [sys.executable, str(ROOT / argv[1]), *argv[2:]]
        else:
            extra = TINY_FLAGS if argv[1] in ("evolve", "eval") else []
            if argv[1] == "evolve":
                extra = extra + ["--iterations", "2", "--cascade-steps", "1024"]
            cmd = [sys.executable, "-m", "limen.cli", *argv[1:], *extra]
        r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"{line}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"


def test_the_docs_walkthrough_runs_as_written(tmp_path):
    lines = walkthrough_commands()
    assert lines[0] == "limen new-task red-ball" and any("check-task" in x for x in lines)
    assert any("cascade_gate.py" in x for x in lines)
    run_walkthrough(lines, tmp_path)
    assert (tmp_path / "red_ball.py").is_file()
    assert (tmp_path / "runs" / "red-ball" / "best_interface.py").is_file()
    records = (tmp_path / "runs" / "red-ball" / "candidates.jsonl").read_text().splitlines()
    assert len(records) == 3  # the default and 2 offline children


def test_new_task_refuses_what_it_cannot_write(tmp_path):
    assert limen("new-task", "red-ball", cwd=tmp_path).returncode == 0
    again = limen("new-task", "red-ball", cwd=tmp_path)
    assert again.returncode == 2 and "red_ball.py exists" in again.stderr
    bad = limen("new-task", "Red Ball", cwd=tmp_path)
    assert bad.returncode == 2 and "lower-case letters" in bad.stderr
    missing = limen("new-task", "arm", "--kind", "mujoco", "--model", "nope.xml", cwd=tmp_path)
    assert missing.returncode == 2 and "model file not found: nope.xml" in missing.stderr
    wrong = limen("new-task", "grid", "--model", "x.xml", cwd=tmp_path)
    assert wrong.returncode == 2 and "--kind mujoco" in wrong.stderr


def test_the_mujoco_template_passes_check_task_on_the_example_and_on_a_scene_file(tmp_path):
    pytest.importorskip("mujoco")
    from limen.authoring.mujoco import playground_dir

    r = limen("new-task", "puck-reach", "--kind", "mujoco", "--out", "puck.py", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    check = limen("check-task", "puck.py", cwd=tmp_path)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "PASS" in check.stdout and "0.99 = PPO discount" in check.stdout
    # a scene file of the user's own, with includes relative to it
    scene = playground_dir() / "dm_control_suite" / "xmls" / "reacher.xml"
    r = limen("new-task", "arm-reach", "--kind", "mujoco", "--model", str(scene), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    # named through the package, not this venv's path (the file must run elsewhere)
    text = (tmp_path / "arm_reach.py").read_text()
    assert "mj.playground_dir() / 'dm_control_suite/xmls/reacher.xml'" in text
    assert str(scene) not in text
    check = limen("check-task", "arm_reach.py", cwd=tmp_path)
    assert check.returncode == 0, check.stdout + check.stderr


def test_the_mujoco_walkthrough_with_sensors_runs_as_written(tmp_path):
    """The MuJoCo template with its sensors: check-task passes it in both modes, limen
    tasks shows the sensors, and the default trains by name in sim and robot mode."""
    pytest.importorskip("mujoco")
    lines = walkthrough_commands("Your own MuJoCo task, with sensors")
    assert lines[0] == "limen new-task arm-reach --kind mujoco"
    assert any("--interface robot-default" in x for x in lines)
    run_walkthrough(lines, tmp_path)
    shown = limen("tasks", "arm_reach.py", cwd=tmp_path).stdout
    assert "robot mode (--observe robot): φ reads 4 sensors" in shown
    assert "joint_pos" in shown and "joint_states (sensor_msgs/JointState .position)" in shown
    check = limen("check-task", "arm_reach.py", "--json", cwd=tmp_path)
    found = {(f["section"], f["name"], f["field"]): f["status"]
             for f in __import__("json").loads(check.stdout)["findings"]}
    assert found[("success", "success path", "success_states")] == "ok"
    assert any(s == "ok" for (sec, *_), s in found.items() if sec == "robot")
    robot = (tmp_path / "arm_robot.py").read_text()
    phi = robot.split("def get_observation")[1].split("def compute_reward")[0]
    assert "state.sensors" in phi and "state.info" not in phi  # φ reads the sensors alone
