"""What a sandboxed worker starts with: a scrubbed environment, no network where the kernel
lets it enter a private network namespace, and a kernel cap on its tasks where one holds.
The parent-side watchdog over the worker's process tree lives here too (it works as root,
where the kernel's per-user process limit does not)."""

from __future__ import annotations

import ctypes
import os
import resource
import signal
import threading
import time
from typing import Mapping

# Names and prefixes a worker needs: Python, JAX/XLA, CUDA, thread pools, the tasks' assets.
ALLOWED_NAMES = frozenset({
    "PATH", "HOME", "USER", "LOGNAME", "LANG", "LANGUAGE", "TZ", "TMPDIR", "TMP", "TEMP",
    "XDG_CACHE_HOME", "VIRTUAL_ENV", "CONDA_PREFIX", "LD_LIBRARY_PATH",
    "PYTHONPATH", "PYTHONHASHSEED", "PYTHONDONTWRITEBYTECODE", "PYTHONUNBUFFERED",
    "PYTHONWARNINGS", "PYTHONIOENCODING", "PYTHONUTF8", "PYTHONNOUSERSITE",
    "PYTHONPYCACHEPREFIX", "PYTHONFAULTHANDLER", "OPENBLAS_NUM_THREADS",
    "HIP_VISIBLE_DEVICES", "ROCR_VISIBLE_DEVICES", "PYOPENGL_PLATFORM",
    "_ROS_WHEELS_BOOTSTRAP_COMPLETE"})  # else the ROS wheels' .pth re-executes Python
ALLOWED_PREFIXES = ("LC_", "CUDA_", "NVIDIA_", "XLA_", "JAX_", "TF_CPP_", "OMP_", "MKL_",
                    "LIMEN_", "MUJOCO_", "COVERAGE_")
SECRET_SUFFIXES = ("_KEY", "_SECRET")
SECRET_PARTS = ("TOKEN", "PASSWORD", "PASSWD", "SECRET", "CREDENTIAL", "API_KEY")

CLONE_NEWUSER = 0x10000000
CLONE_NEWNET = 0x40000000
PR_SET_CHILD_SUBREAPER = 36


def why_secret(name: str) -> str:
    """Why ``name`` may never reach a worker ("" when it may)."""
    upper = name.upper()
    if upper.endswith("_PROXY"):
        return "a proxy setting (a worker has no network)"
    if upper.endswith(SECRET_SUFFIXES) or any(p in upper for p in SECRET_PARTS):
        return "named like a secret (*_KEY, *TOKEN*, *SECRET*, *PASSWORD*, *CREDENTIAL*)"
    return ""


def _allowed(name: str) -> bool:
    return name in ALLOWED_NAMES or name.startswith(ALLOWED_PREFIXES)


def child_env(parent: Mapping[str, str], extra: Mapping[str, str]) -> dict:
    """The worker's whole environment: the allowed part of ``parent`` plus ``extra``.
    A secret-like name in ``parent`` is dropped; in ``extra`` it is refused (ValueError),
    since a caller who passes one explicitly is making a mistake we should not hide."""
    for name in extra:
        why = why_secret(name)
        if why:
            raise ValueError(f"a worker runs generated code and never gets {name}: {why}")
    env = {k: v for k, v in parent.items() if _allowed(k) and not why_secret(k)}
    env.update({str(k): str(v) for k, v in extra.items()})
    return env


def _unshare(flags: int) -> None:
    if hasattr(os, "unshare"):  # Python >= 3.12
        os.unshare(flags)
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(flags) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err))


def _enter_user_and_net_namespace() -> None:
    uid, gid = os.getuid(), os.getgid()
    _unshare(CLONE_NEWUSER | CLONE_NEWNET)
    # Map ourselves to ourselves: files keep their owners, the XLA cache stays writable.
    with open("/proc/self/setgroups", "w") as f:
        f.write("deny")
    with open("/proc/self/uid_map", "w") as f:
        f.write(f"{uid} {uid} 1")
    with open("/proc/self/gid_map", "w") as f:
        f.write(f"{gid} {gid} 1")


def _probe_user_namespace() -> str:
    """Try the user + network namespace in a throwaway child first: a namespace entered
    whose uid map then fails cannot be left, and would leave the worker owning nothing.
    Returns "" when it works, else the child's error."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        try:
            _enter_user_and_net_namespace()
            os._exit(0)
        except BaseException as e:
            os.write(write, f"{type(e).__name__}: {e}".encode()[:500])
            os._exit(1)
    os.close(write)
    with os.fdopen(read, "rb") as f:
        why = f.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    return "" if os.waitstatus_to_exitcode(status) == 0 else why or f"probe status {status}"


def leave_network() -> str:
    """Put this (single-threaded) process in a new network namespace holding only a
    loopback that is down. Root needs no user namespace for that, so its uid and
    capabilities stay as they were; anyone else enters a user namespace mapping only
    their own uid and gid. Returns "" on success, else why the network is still there."""
    if os.geteuid() != 0:
        why = _probe_user_namespace()
        if why:
            return f"unshare(CLONE_NEWUSER|CLONE_NEWNET) and an identity uid map: {why}"
        _enter_user_and_net_namespace()
        return ""
    try:
        _unshare(CLONE_NEWNET)
        return ""
    except OSError as e:
        return f"unshare(CLONE_NEWNET) as root: {e.strerror or e}"


def cap_tasks(tasks: int, own_user_namespace: bool) -> str:
    """RLIMIT_NPROC counts threads and processes of the uid. It caps this worker alone only
    inside its own user namespace, and never binds root. Returns how tasks are capped."""
    if os.geteuid() == 0:
        return "no kernel cap (root is exempt from RLIMIT_NPROC)"
    if not own_user_namespace:
        return "no kernel cap (RLIMIT_NPROC would count all of this user's processes)"
    _, hard = resource.getrlimit(resource.RLIMIT_NPROC)
    cap = tasks if hard == resource.RLIM_INFINITY else min(tasks, hard)
    resource.setrlimit(resource.RLIMIT_NPROC, (cap, cap))
    return f"RLIMIT_NPROC {cap} tasks in the worker's own user namespace"


_PR_SET_NO_NEW_PRIVS = 38


def no_new_privileges() -> str:
    """No new privileges for this process and all it starts, for good: nothing it runs
    gains a setuid binary's or a file capability's powers. Capabilities a root worker has
    are kept: bubblewrap needs them to build a tracer's namespaces as root (it was tried:
    without them it cannot write the tracer's uid map). Returns what it did."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        return f"no_new_privs refused: {os.strerror(ctypes.get_errno())}"
    return "no_new_privs"


def become_subreaper() -> None:
    """Orphans of a job's processes come back to the worker, where the watchdog sees them."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _children(pid: int, main_thread_only: bool = False) -> list[int]:
    try:
        tids = [str(pid)] if main_thread_only else os.listdir(f"/proc/{pid}/task")
    except OSError:
        return []
    out = []
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(c) for c in f.read().split()]
        except OSError:
            continue
    return out


def descendants(pid: int, all_threads: bool = True) -> list[int]:
    """Every live process below ``pid`` (threads not counted). ``all_threads=False`` looks
    only at children of ``pid``'s main thread (where jobs run): one read instead of one per
    thread, which for a JAX worker with hundreds of threads costs milliseconds."""
    found = _children(pid, main_thread_only=not all_threads)
    todo = list(found)
    while todo:
        kids = _children(todo.pop())
        found += kids
        todo += kids
    return found


def _signal_all(pids, sig) -> None:
    for p in pids:
        try:
            os.kill(p, sig)
        except OSError:
            pass


def stat_fields(pid: int) -> list[str] | None:
    """``/proc/PID/stat`` after the command name (state, ppid, pgrp, session, ...), or
    None when the process is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split() or None
    except (OSError, IndexError):
        return None


def _dead(pid: int) -> bool:
    fields = stat_fields(pid)
    return fields is None or fields[0] in ("Z", "X")  # a zombie only waits for its reaper


def kill_tree(pid: int, wait_s: float = 2.0, below_only: bool = False) -> None:
    """SIGKILL ``pid`` (unless ``below_only``) and everything below it, stopped first so
    nothing forks meanwhile, and wait until they have died (SIGKILL acts asynchronously)."""
    root = [] if below_only else [pid]
    first = descendants(pid)
    _signal_all(root + first, signal.SIGSTOP)
    tree = root + list(set(first) | set(descendants(pid)))
    _signal_all(tree, signal.SIGKILL)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and not all(_dead(p) for p in tree):
        time.sleep(0.005)


def exit_with_parent(parent: int, interval_s: float = 0.5) -> None:
    """End this process and all below it once ``parent`` is gone. Without it a worker whose
    driver was killed (SIGKILL, a lost terminal) trains on to its job's time limit, holding
    its share of the GPU while the resumed run starts new workers beside it."""
    def watch():
        while os.getppid() == parent:
            time.sleep(interval_s)
        kill_tree(os.getpid(), below_only=True)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="limen-parent-watch").start()
