"""``limen new-task``: a commented task file to start from, which passes ``limen check-task``
as written (``limen.task_tools.templates``)."""

from __future__ import annotations

import re
from pathlib import Path

from limen.task_tools import templates

KINDS = ("gridworld", "mujoco")
NAME = re.compile(r"^[a-z][a-z0-9-]*$")


def task_file(name: str) -> str:
    """The file a task of this name goes in: ``my-task`` -> ``my_task.py``."""
    return name.replace("-", "_") + ".py"


def render(name: str, kind: str, model: str | None = None) -> str:
    """The template's text for task ``name`` (``model``: a MuJoCo scene file)."""
    if not NAME.match(name):
        raise ValueError(f"task name {name!r}: lower-case letters, digits and '-', "
                         "starting with a letter (e.g. my-reach)")
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r}: one of {', '.join(KINDS)}")
    if kind == "gridworld":
        if model is not None:
            raise ValueError("--model is for --kind mujoco (a MuJoCo scene file)")
        return templates.GRIDWORLD.format(name=name)
    if model is not None:
        path = Path(model).resolve()
        if not path.is_file():
            raise ValueError(f"model file not found: {model}")
        return templates.MUJOCO.format(name=name, model=model_expression(path),
                                       model_doc=f"the model {path.name}")
    return templates.MUJOCO.format(name=name, model="None",
                                   model_doc="the inline example model (a puck on a table)")


def model_expression(path: Path) -> str:
    """The template's MODEL: a scene from the installed MuJoCo Playground through its
    folder, as the shipped tasks name theirs, so the file runs where the package is
    installed elsewhere (another venv, another machine); any other file by its path."""
    from limen.authoring.mujoco import playground_dir

    try:
        inside = path.relative_to(playground_dir().resolve())
    except (ValueError, OSError, ImportError):  # elsewhere, or the package is missing
        return repr(str(path))
    return f"mj.playground_dir() / {inside.as_posix()!r}"


def write_task(name: str, kind: str, model: str | None = None,
               out: str | Path | None = None) -> Path:
    """Write the task file (``./<name>.py`` unless ``out``); never over an existing file."""
    path = Path(out) if out is not None else Path(task_file(name))
    text = render(name, kind, model)
    if path.exists():
        raise FileExistsError(f"{path} exists; choose another --out")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
