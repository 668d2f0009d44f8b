"""A task's own default, by name: ``limen eval --interface default`` trains it, and
``limen export`` writes it as a file that scores the same on the same seed."""

from __future__ import annotations

import json

import pytest

from limen.cli import main

from conftest import TINY

FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]


def _eval(capsys, *args) -> dict:
    assert main(["eval", "--task", "gridworld-easy", "--no-sandbox", "--json", "--seed", "3",
                 *FLAGS, *args]) == 0
    return json.loads(capsys.readouterr().out.splitlines()[0])


def test_the_default_by_name_and_its_exported_file_train_alike(tmp_path, capsys):
    out = tmp_path / "easy_default.py"
    assert main(["export", "gridworld-easy", "--out", str(out)]) == 0
    text = out.read_text()
    from limen.core.task import load_task

    easy = load_task("gridworld-easy")
    assert easy.default_observation.strip() in text and easy.default_reward.strip() in text
    assert "def get_observation" in text and "def compute_reward" in text
    assert "limen eval --task gridworld-easy --interface THIS_FILE" in text
    capsys.readouterr()
    by_name = _eval(capsys, "--interface", "default")
    from_file = _eval(capsys, "--interface", str(out))
    assert by_name["ok"] and by_name["stage"] == "full"
    assert by_name["per_seed"] == from_file["per_seed"]  # the same programs, the same seeds
    assert by_name["obs_dim"] == from_file["obs_dim"]


def test_export_prints_the_robot_default_and_refuses_what_it_cannot(capsys):
    pytest.importorskip("mujoco")
    assert main(["export", "reacher-reach", "--observe", "robot"]) == 0
    robot = capsys.readouterr().out
    from limen.core.task import load_task

    assert load_task("reacher-reach", "robot").default_observation.strip() in robot
    assert "state.sensors" in robot  # φ over the sensors alone
    assert "--observe robot" in robot
    assert main(["export", "no-such-task"]) == 2
    assert "unknown task" in capsys.readouterr().err
    assert main(["eval", "--task", "gridworld-easy", "--interface", "robot-default",
                 "--observe", "sim"]) == 2
    assert "robot-mode default" in capsys.readouterr().err
