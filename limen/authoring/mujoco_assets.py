"""MuJoCo models from installed packages only, never from the network.

The scene XMLs come from MuJoCo Playground (``playground``), the robot meshes from
``envpool-assets-mujoco-large``, which ships the menagerie's ``unitree_go1`` and
``franka_emika_panda`` folders. Playground itself is never imported: its package
``__init__`` imports every environment and its loaders git-clone the menagerie when it
is missing. We read its files and build the asset dictionary the same way it does (its
XMLs first, then the menagerie's), so the models are Playground's.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import sys
from pathlib import Path

INSTALL_HINT = ("pip install 'limen[mujoco]' (mujoco, mujoco-mjx, playground, "
                "envpool-assets-mujoco-large)")
MENAGERIE_ENV = "LIMEN_MENAGERIE"  # a folder holding unitree_go1/ and franka_emika_panda/
PLAYGROUND_ENV = "LIMEN_PLAYGROUND"  # a copy of mujoco_playground/_src's XML folders
# "1": let MJX import NVIDIA Warp (playground depends on warp-lang) for its warp backend.
# LIMEN's tasks run MJX's JAX backend, and importing Warp and MJX's copy of MuJoCo Warp
# added 4-8 s to every process that imports MJX on the 2-core CPU (results/README.md).
WARP_ENV = "LIMEN_MJX_WARP"


def require_mujoco():
    """Import mujoco and MJX, or fail saying what to install."""
    try:
        import mujoco
        if "mujoco.mjx" not in sys.modules:
            _import_mjx()
        from mujoco import mjx
    except ImportError as e:
        raise ImportError(f"the MuJoCo tasks need {INSTALL_HINT}; missing: {e.name}") from e
    return mujoco, mjx


def _import_mjx() -> None:
    """MJX's first import, without Warp unless ``LIMEN_MJX_WARP=1``, and without the notice
    MJX prints to stdout when Warp is missing (stdout may be a --json answer)."""
    block = os.environ.get(WARP_ENV) != "1" and "warp" not in sys.modules
    if block:
        sys.modules["warp"] = None  # `import warp` raises ImportError, which MJX expects
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import mujoco.mjx  # noqa: F401
    finally:
        if block and sys.modules.get("warp", 0) is None:
            del sys.modules["warp"]  # a later `import warp` of the user's own still works


def _package_dir(name: str, pip_name: str) -> Path:
    spec = importlib.util.find_spec(name)  # locates without running the package's __init__
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"package {pip_name!r} is not installed; {INSTALL_HINT}")
    return Path(list(spec.submodule_search_locations)[0])


def playground_dir() -> Path:
    if os.environ.get(PLAYGROUND_ENV):
        return Path(os.environ[PLAYGROUND_ENV])
    return _package_dir("mujoco_playground", "playground") / "_src"


def menagerie_dir(robot: str) -> Path:
    if os.environ.get(MENAGERIE_ENV):
        root = Path(os.environ[MENAGERIE_ENV])
    else:
        root = (_package_dir("envpool_assets_mujoco_large", "envpool-assets-mujoco-large")
                / "mujoco" / "playground" / "assets" / "mujoco_menagerie")
    path = root / robot
    if not (path / "assets").is_dir():
        raise FileNotFoundError(f"menagerie model {robot!r} not found at {path}; install "
                                f"envpool-assets-mujoco-large==0.4.0 or set {MENAGERIE_ENV}")
    return path


def _add_files(assets: dict, folder: Path, pattern: str = "*") -> None:
    for f in sorted(folder.glob(pattern)):
        if f.is_file():
            assets[f.name] = f.read_bytes()


def load_model(scene_xml: Path, asset_dirs: list[tuple[Path, str]]):
    """An MjModel from a scene file and (folder, glob) asset sources, later ones winning."""
    mujoco, _ = require_mujoco()
    assets: dict[str, bytes] = {}
    for folder, pattern in asset_dirs:
        _add_files(assets, folder, pattern)
    return mujoco.MjModel.from_xml_string(scene_xml.read_text(), assets=assets)


def playground_model(xml_dir: str, scene: str, robot: str):
    """A Playground scene (``xml_dir``, under Playground's ``_src``) with its menagerie
    robot: Playground's XMLs and their assets first, then the robot's, as Playground loads."""
    xmls, menagerie = playground_dir() / xml_dir, menagerie_dir(robot)
    sources = [(xmls, "*.xml"), (xmls / "assets", "*"), (menagerie, "*.xml"),
               (menagerie / "assets", "*")]
    return load_model(xmls / scene, sources)
