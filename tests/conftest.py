import atexit
import os
import shutil
import sys
import tempfile

import pytest

# Tests run on the CPU with small budgets; keep XLA from grabbing every core's worth of threads.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Most tests are compile-bound: LLVM at level 1 (of 3) compiles XLA's CPU code faster, and
# runs it about as fast (level 0 ran the MJX step 8x slower), and XLA's classic CPU
# emitters compile a third faster again where the new fusion emitters run a candidate's
# full budget faster: on seven of the heaviest test files, 1232 s against 1532 s
# (results/README.md, "XLA's CPU flags in the tests"). Set before JAX starts, here and in
# every worker and node the tests start (they inherit them); the caller's own flags win
# (XLA keeps the last). The main job (./run.sh) keeps XLA's defaults.
os.environ["XLA_FLAGS"] = " ".join(
    ["--xla_backend_optimization_level=1", "--xla_cpu_use_fusion_emitters=false",
     os.environ.get("XLA_FLAGS", "")]).strip()
sys.path.insert(0, os.path.dirname(__file__))  # sandbox job helpers for the worker processes
# Many tests train the same default interfaces: XLA's persistent cache (inherited by the
# sandboxed workers and node processes) compiles each graph once per session.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="limen-xla-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], True)
# ... graphs under a second's compile included, as limen.core.task.worker_env has its workers do.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

from limen.training import cpu_linalg  # noqa: E402

# Tests train in this process too: it installs the CPU lowerings, as every entry point
# that runs JAX does (limen/training/cpu_linalg.py says where).
cpu_linalg.install()


@pytest.fixture(scope="session")
def easy():
    from limen.core.task import load_task
    return load_task("gridworld-easy")


@pytest.fixture(scope="session")
def medium():
    from limen.core.task import load_task
    return load_task("gridworld-medium")


@pytest.fixture(scope="session")
def hard():
    from limen.core.task import load_task
    return load_task("gridworld-hard")


# Budgets that exercise every stage (cascade, full, several seeds) in seconds.
TINY = {"num_envs": 32, "num_steps": 8, "full_steps": 1024, "cascade_steps": 512, "chunks": 4,
        "seeds": 2, "eval_episodes": 8, "cascade_threshold": 0.0}


@pytest.fixture(scope="session")
def ros_ws(tmp_path_factory):
    """One colcon build of ros_ws for all ROS tests (about 20 s each on 2 cores); tests
    copy its environment before changing it."""
    from ros_nodes import build_workspace
    base = tmp_path_factory.mktemp("ros_ws")
    return {"env": build_workspace(base), "base": base,
            "share": base / "install" / "limen_ros" / "share" / "limen_ros"}


@pytest.fixture(scope="session")
def ros_env(ros_ws):
    return dict(ros_ws["env"])
