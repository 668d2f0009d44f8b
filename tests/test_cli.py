"""The command line: eval names the stage on rejection, tasks lists the task files."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import TINY

BAD = "import os\ndef get_observation(state):\n    return 1\ndef compute_reward(s, a, n):\n    return 0.0\n"


def limen(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "limen.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_eval_rejects_with_stage_and_reason(tmp_path):
    f = tmp_path / "bad.py"
    f.write_text(BAD)
    r = limen("eval", "--task", "gridworld-easy", "--interface", str(f))
    assert r.returncode == 2
    assert "stage 'policy'" in r.stderr and "import os" in r.stderr


def test_eval_missing_file_and_unknown_task(tmp_path):
    r = limen("eval", "--task", "gridworld-easy", "--interface", str(tmp_path / "nope.py"))
    assert r.returncode == 2 and "interface file not found" in r.stderr
    r = limen("score", str(tmp_path / "no-bag"), "--interface", str(tmp_path / "nope.py"))
    assert r.returncode == 2 and "bag not found" in r.stderr
    f = tmp_path / "x.py"
    f.write_text(BAD)
    r = limen("eval", "--task", "no-such-task", "--interface", str(f))
    assert r.returncode == 2 and "gridworld-easy" in r.stderr
    r = limen("eval", "--task", "gridworld-easy", "--interface", str(f), "--reward",
              str(tmp_path / "r.py"))  # a missing --reward is an error too, not a traceback
    assert r.returncode == 2 and "reward file not found" in r.stderr
    r = limen("eval", "--task", "gridworld-easy", "--interface", str(f),
              "--cascade-metric", "train_return")
    assert r.returncode == 2 and "--cascade-metric 'train_return'" in r.stderr
    r = limen("evolve", "--task", "gridworld-easy", "--out", str(tmp_path / "run"),
              "--cascade-metric", "eval_lenght")
    assert r.returncode == 2 and "eval_success, eval_length" in r.stdout + r.stderr
    assert not (tmp_path / "run").exists()


def test_eval_trains_and_scores_an_exported_interface(tmp_path, easy):
    from limen.safety.program import Interface, combine

    f = tmp_path / "default.py"
    f.write_text(combine(Interface(easy.default_observation, easy.default_reward), "default"))
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    r = limen("eval", "--task", "gridworld-easy", "--interface", str(f), *flags,
              "--policy", str(tmp_path / "bundle"))
    assert r.returncode == 0, r.stderr
    assert "gridworld-easy: success" in r.stdout and "obs dim 98" in r.stdout
    # the exported bundle is one the robot side loads: interface and a NumPy actor
    from limen.training.policy import load_policy

    policy = load_policy(tmp_path / "bundle")
    assert policy.obs_dim == 98 and "def get_observation" in policy.interface_source
    assert f"saved to {tmp_path / 'bundle'}" in r.stdout


def test_tasks_lists_the_three_gridworlds():
    r = limen("tasks")
    assert r.returncode == 0
    for name in ("gridworld-easy", "gridworld-medium", "gridworld-hard"):
        assert name in r.stdout


def test_a_task_file_outside_the_package_is_a_task(tmp_path):
    f = tmp_path / "my_task.py"
    f.write_text("from limen_tasks.gridworld_easy import TASK as _easy\n"
                 "import dataclasses\nTASK = dataclasses.replace(_easy, name='my-task')\n")
    r = limen("eval", "--task", str(f), "--interface", str(tmp_path / "missing.py"))
    assert r.returncode == 2 and "interface file not found" in r.stderr


NOISY_SCORE = """
import os, sys
from limen import cli
from limen.cli import runs
real = runs.cmd_score
def noisy(args):
    print("a library's notice")  # as mujoco_mjx prints 'Failed to import warp' at import
    os.system("echo a child process notice")  # the sandbox worker inherits fd 1
    return real(args)
runs.cmd_score = noisy
sys.exit(cli.main(sys.argv[1:]))
"""


def test_json_stdout_holds_the_json_alone():
    # A 5-seed go1 re-training's --json file began with mjx's import notice: unparseable.
    bag = Path(__file__).resolve().parent.parent / "bags" / "gridworld-easy-c0000"
    r = subprocess.run([sys.executable, "-c", NOISY_SCORE, "score", str(bag / "bag"),
                        "--interface", str(bag / "policy" / "interface.py"), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["match"] is True and r.stdout.count("\n") == 1
    assert "a library's notice" in r.stderr and "a child process notice" in r.stderr


def test_evolve_says_what_is_wrong_with_a_resumed_runs_settings(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"task": "gridworld-easy", "evolve": "both"}))
    r = limen("evolve", "--out", str(run), "--resume")
    assert r.returncode == 2
    assert "error: unknown evolve mode 'both': joint, reward or obs" in r.stdout + r.stderr
    assert not (run / "candidates.jsonl").exists()


def test_the_evolve_flags_cover_every_setting_and_ablate_shares_them():
    """Settings is mapped to flags once (limen/cli/common.py: a field's own flag, or a
    SHAPED one); a field added to Settings without a flag, or a flag renamed away from its
    field, fails here rather than going silently unset."""
    from dataclasses import fields

    from limen.cli import parser
    from limen.cli.common import NOT_FLAGS, SHAPED
    from limen.core.settings import Settings

    sub = next(a for a in parser()._actions if a.dest == "cmd")
    dests = {name: {a.dest for a in p._actions} for name, p in sub.choices.items()}
    names = {f.name for f in fields(Settings)}
    plain = names - set(SHAPED) - set(NOT_FLAGS)
    assert plain - dests["evolve"] == set()
    assert set(SHAPED) | set(NOT_FLAGS) <= names  # no stale entry
    # ablate takes the run flags by the same names (the rest keep Settings' defaults)
    shared = {"task", "seed", "seconds", "memory_mb", "workers", "workers_per_device",
              "fitness", "max_cost", "mutator", "iterations", "prompts", "prices"}
    assert shared <= dests["ablate"] & plain


def test_settings_resume_is_one_rule(tmp_path):
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    store = RunStore(tmp_path / "run")
    first = Settings(task="gridworld-easy", iterations=3, workers=1, observe="sim",
                     ppo={"preset": "paper", "network": "gru"})
    store.create({**first.__dict__, "created": "then"})
    again = Settings.resume(store, {"iterations": 9, "workers": 2, "seed": 5, "batch": None})
    assert (again.iterations, again.workers, again.seed) == (9, 2, 0)  # a seed is the run's
    assert Settings.resume(store, {"ppo": {"preset": "paper"}}).ppo == first.ppo
    with pytest.raises(ValueError, match="keeps the trainer it started with \\(paper\\)"):
        Settings.resume(store, {"ppo": {}})
    with pytest.raises(ValueError, match="keeps its mode \\(sim\\)"):
        Settings.resume(store, {"observe": "robot"})
    robust = RunStore(tmp_path / "robust")  # a change on resume is checked as a new run's
    robust.create({**Settings(fitness="robust").__dict__, "created": "then"})
    with pytest.raises(ValueError, match="--batch trains each genome once"):
        Settings.resume(robust, {"batch": 4})


def test_eval_lines_name_the_tasks_error():
    from limen.core.task import load_task
    from limen.report.display import chunk_line

    event = {"stage": "full", "chunk": 2, "chunks": 4,
             "point": {"steps": 512, "success": [0.5, 1.0], "length": [40, 60],
                       "error": [0.04, 0.02], "run_s": 3.0}}
    assert ", mean_dist 0.03," in chunk_line(event, "mean_dist")
    pytest.importorskip("mujoco")
    assert load_task("panda-track").error_name == "mean_dist"  # its tracking error, m


def test_the_ros_evolve_nodes_parameters_are_settings_or_its_own():
    """The ROS evolve node maps its parameters onto Settings.start by name: each is a
    Settings field, a budget field, or one the node itself uses (named here)."""
    import ast
    from dataclasses import fields

    from limen.core.settings import Settings
    from limen.core.task import Budget

    src = (Path(__file__).resolve().parents[1] / "ros_ws" / "src" / "limen_ros" / "limen_ros"
           / "evolve_node.py").read_text()
    tree = ast.parse(src)
    declared = {e.elts[0].value for node in ast.walk(tree) if isinstance(node, ast.List)
                for e in node.elts if isinstance(e, ast.Tuple) and len(e.elts) == 2
                and isinstance(e.elts[0], ast.Constant) and isinstance(e.elts[0].value, str)}
    budget_int = next(n.value for n in tree.body if isinstance(n, ast.Assign)
                      and n.targets[0].id == "BUDGET_INT")
    declared |= {e.value for e in budget_int.elts}
    node_own = {"out", "resume", "parallel", "timeout_s", "reoffer_s", "rollout",
                "model", "base_url"}  # the LLM pair goes into Settings.llm
    known = {f.name for f in fields(Settings)} | set(Budget._fields) | node_own
    assert declared - known == set() and {"task", "iterations", "observe"} <= declared
