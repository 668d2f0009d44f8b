"""Helpers for tests that start the limen_ros executables as ``ros2 run`` finds them."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build_workspace(base: Path) -> dict:
    """colcon build of ros_ws into ``base``; the environment after sourcing its setup.bash."""
    colcon = Path(sys.executable).parent / "colcon"
    subprocess.run([str(colcon), "--log-base", str(base / "log"), "build", "--base-paths",
                    str(ROOT / "ros_ws" / "src"), "--build-base", str(base / "build"),
                    "--install-base", str(base / "install")],
                   check=True, cwd=base, capture_output=True, timeout=300)
    venv = str(Path(sys.executable).parent.parent)
    script = (f"export AMENT_PREFIX_PATH={venv}; source {base}/install/setup.bash >/dev/null; "
              "env -0")
    out = subprocess.run(["bash", "-c", script], check=True, capture_output=True).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               JAX_PLATFORMS="cpu")
    return env


def executable(env: dict, name: str) -> str:
    """<prefix>/lib/limen_ros/<exe>, with the prefix from the ament index, as ros2 run does."""
    old = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    try:
        from ament_index_python.packages import get_package_prefix
        prefix = get_package_prefix("limen_ros")
    finally:
        if old is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = old
    path = Path(prefix) / "lib" / "limen_ros" / name
    assert path.is_file() and os.access(path, os.X_OK), path
    return str(path)


class Nodes:
    """Started node processes (each its own process group), all killed at close."""

    def __init__(self, env: dict, domain: int, logdir: Path):
        self.env = {**env, "ROS_DOMAIN_ID": str(domain)}
        self.logdir = logdir
        self.procs = {}

    def start(self, label: str, exe: str, **params) -> subprocess.Popen:
        args = [executable(self.env, exe), "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={v}"]
        log = open(self.logdir / f"{label}.log", "w")
        proc = subprocess.Popen(args, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.procs[label] = proc
        return proc

    def log(self, label: str) -> str:
        return (self.logdir / f"{label}.log").read_text()

    def wait_log(self, label: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.log(label):
            assert self.procs[label].poll() is None, f"{label} exited:\n{self.log(label)[-3000:]}"
            assert time.monotonic() < deadline, f"no {text!r} from {label}:\n{self.log(label)[-3000:]}"
            time.sleep(0.2)

    def kill(self, label: str, sig=signal.SIGKILL) -> None:
        proc = self.procs[label]
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                pass
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(15)

    def close(self) -> None:
        for label in list(self.procs):
            self.kill(label, signal.SIGTERM)
