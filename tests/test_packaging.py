"""What is installed: limen's packages, and tasks/ under a name of ours (``limen_tasks``,
not a top-level ``tasks`` that another project's install would overwrite); the core finds
the tasks by that name, installed or in a checkout, and imports none of them itself."""

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def setuptools_config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def package_folders() -> set[str]:
    """Every folder of limen/ is a package (prompts/ a namespace one, holding data)."""
    found = {"limen"}
    for d in (ROOT / "limen").rglob("*"):
        if d.is_dir() and d.name != "__pycache__":
            found.add(".".join(d.relative_to(ROOT).parts))
    return found


def test_every_package_is_listed_and_tasks_install_as_limen_tasks():
    config = setuptools_config()
    assert set(config["packages"]) == package_folders() | {"limen_tasks"}, \
        "a package folder was added or removed: list it in pyproject.toml"
    assert config["package-dir"] == {"limen_tasks": "tasks"}


def test_the_installed_limen_tasks_is_this_checkouts_tasks_folder():
    import limen_tasks

    assert Path(limen_tasks.__file__).resolve().parent == ROOT / "tasks"


def test_no_module_under_limen_imports_a_task_package():
    for path in (ROOT / "limen").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in ("tasks", "limen_tasks"), (path, name)


CHECKOUT = """
import importlib.util, sys
# As a checkout on PYTHONPATH with nothing installed: without the editable install's finder.
sys.meta_path[:] = [f for f in sys.meta_path if "__editable__" not in f.__module__]
if importlib.util.find_spec("limen_tasks") is not None:
    print("installed"); sys.exit()
from limen.core.task import load_task
ids = load_task(sys.argv[1])
import limen, limen_tasks
print(limen.__file__, limen_tasks.__path__[0], ids["PYRAMID"])
"""


def test_a_checkout_run_finds_the_tasks_under_the_installed_name(tmp_path):
    user = tmp_path / "user_task.py"  # a user's file that imports a shipped task module
    user.write_text("from limen_tasks.gridworld_easy import TASK as EASY\nTASK = EASY.constants\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", CHECKOUT, str(user)], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    if out.stdout.strip() == "installed":
        pytest.skip("limen_tasks is installed as files here, not as an editable checkout")
    limen_file, tasks_dir, pyramid = out.stdout.split()
    assert Path(limen_file).parent == ROOT / "limen" and Path(tasks_dir) == ROOT / "tasks"
    assert pyramid == "5"
