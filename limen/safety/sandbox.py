"""Run untrusted work in a child process under wall-clock, memory and process limits.

A :class:`Worker` keeps one child alive across jobs (JAX imports once), watches
its resident memory, elapsed time and process count from the parent, and kills it
(and everything it started) with SIGKILL when a limit is passed. A job that hangs,
runs out of memory, forks too much, segfaults or raises comes back as an
:class:`Outcome` with ``ok=False``; the caller goes on. The next job starts a fresh child.

The child starts clean (:mod:`limen.safety.isolation`): an allowlisted environment (never a
key, token, password or proxy), no file descriptors but its socket and its log, and a
network namespace of its own where the kernel allows one (``Worker.isolation`` says).

Worker and parent speak JSON only, never pickle: the parent holds the keys and the
network, so nothing a child sends can run code in it. Every job carries an id, and the
parent takes a reply only for the job it sent; anything else is counted
(``Worker.dropped``) and dropped. The jobs themselves run no candidate Python: a
candidate comes back from its tracing process as graphs (limen/safety/graphs.py).
"""

from __future__ import annotations

import atexit
import importlib
import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
import weakref
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any, Callable, NamedTuple

from limen.safety import isolation



from limen.core import stop
class Limits(NamedTuple):
    seconds: float = 900.0
    memory_mb: int = 8192
    processes: int = 64  # the worker and all it starts (XLA's GPU compiler may run ptxas)
    tasks: int = 8192  # threads + processes: a kernel cap, only where it binds the worker alone
    network: bool = False  # True keeps the host's network (no namespace of its own)


@dataclass
class Outcome:
    ok: bool
    value: Any = None
    kind: str = ""  # "", "error", "timeout", "memory", "processes", "crash"
    error: str = ""
    trace: str = ""
    seconds: float = 0.0
    warmup_s: float | None = None  # the child's warm-up this job waited for, not in seconds


# Reads its setup from the socket before importing anything else: namespaces need one thread.
_BOOT = ("import json, sys\n"
         "from multiprocessing.connection import Connection\n"
         "conn = Connection(int(sys.argv[1]))\n"
         "setup = json.loads(conn.recv_bytes())\n"
         "sys.path[:] = setup['sys_path']\n"
         "from limen.safety.sandbox import _child_main\n"
         "_child_main(conn, setup)\n")


def _isolate(setup: dict) -> dict:
    if setup["network"]:
        net = "host network (Limits.network=True)"
    else:
        why = isolation.leave_network()
        net = "none: own network namespace" if not why else f"host network: {why}"
    own_userns = net.startswith("none") and os.geteuid() != 0
    isolation.become_subreaper()
    isolation.exit_with_parent(setup["parent"])
    tasks = isolation.cap_tasks(setup["tasks"], own_userns)
    return {"network": net, "tasks": tasks, "privileges": isolation.no_new_privileges()}


def _plain(value):
    """What ``json`` cannot write itself: NumPy and JAX scalars and arrays, paths."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    return str(value)


def send_json(conn, message) -> None:
    conn.send_bytes(json.dumps(message, default=_plain, allow_nan=True).encode())


def _child_main(conn, setup: dict) -> None:
    import faulthandler
    import resource

    info = _isolate(setup)
    faulthandler.enable()  # stderr is the log
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 << 20, 64 << 20))
    send_json(conn, ["ready", info])
    while True:
        try:
            job = json.loads(conn.recv_bytes())
        except EOFError:
            return
        if job is None:
            return
        jid, target, kwargs = job["id"], job["target"], job["kwargs"]
        try:
            module, name = target.rsplit(":", 1)
            fn = getattr(importlib.import_module(module), name)
            value = fn(**kwargs, progress=lambda **msg: send_json(conn, ["progress", jid, msg]))
            send_json(conn, ["result", jid, value])
        except BaseException as e:  # the job's failure is data for the parent
            send_json(conn, ["error", jid, f"{type(e).__name__}: {e}",
                             traceback.format_exc()[-4000:]])
        _reap()


def _reap() -> None:
    """Collect orphans a job left to the worker (it is their subreaper)."""
    try:
        while os.waitpid(-1, os.WNOHANG)[0]:
            pass
    except ChildProcessError:
        pass


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0.0


def _exit_code(pid: int) -> int | None:
    """The child's exit status (minus the signal that killed it), None while it runs. It is
    not reaped, so its pid cannot be reused before :meth:`Worker._kill` walks its tree."""
    try:
        info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
    except ChildProcessError:
        return 0
    if info is None:
        return None
    return info.si_status if info.si_code == os.CLD_EXITED else -info.si_status


def _tail(f, n: int = 3000) -> str:
    try:
        size = os.fstat(f.fileno()).st_size
        return os.pread(f.fileno(), n, max(0, size - n)).decode(errors="replace")
    except (OSError, ValueError):
        return ""


WARMUP_SECONDS = 600.0  # the least a warm-up is given

_LIVE: "weakref.WeakSet[Worker]" = weakref.WeakSet()
atexit.register(lambda: [w._kill() for w in list(_LIVE)])  # as daemonic children were


class Worker:
    """One sandboxed child process that runs jobs given as ``"module:function"``.
    ``env`` is added to the child's scrubbed environment; a secret-like name in it is
    refused with ValueError. ``isolation`` tells, once a child has started, what it got."""

    def __init__(self, limits: Limits = Limits(), max_jobs: int = 25, poll_s: float = 0.05,
                 env: dict | None = None, warmup: tuple[str, dict] | None = None):
        self.limits = limits
        # A job every fresh child runs first (a task's sample states): it starts with the
        # child, overlapping the caller's work, and its time is not charged to a job.
        self.warmup = warmup
        self._warming = False
        self.env = dict(env or {})  # extra environment of the child (its GPU, threads)
        isolation.child_env({}, self.env)  # refuses a secret now, not at the first job
        self.max_jobs = max_jobs
        self.poll_s = poll_s
        self.isolation: dict = {}
        self.dropped = 0  # replies that were not JSON, or not for the job in hand
        self._ids = itertools.count(1)
        self._job_id = None
        self._proc = None
        self._conn = None
        self._jobs = 0
        self._log = None

    def _start(self) -> None:
        ours, theirs = socket.socketpair()
        self._close_log()
        # Nameless (unlinked at once): a parent killed by SIGKILL leaves no file behind.
        self._log = tempfile.TemporaryFile(prefix="limen-worker-")
        env = isolation.child_env(os.environ, self.env)
        # The tracing processes this worker starts get its limits (limen/safety/graphs.py).
        env.setdefault("LIMEN_TRACE_MEMORY_MB", str(self.limits.memory_mb))
        env.setdefault("LIMEN_TRACE_SECONDS", str(self.limits.seconds))
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-c", _BOOT, str(theirs.fileno())], env=env, close_fds=True,
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=self._log,
                stderr=self._log)
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        send_json(self._conn, {"sys_path": list(sys.path), "network": self.limits.network,
                               "tasks": self.limits.tasks, "parent": os.getpid()})
        self._jobs = 0
        _LIVE.add(self)
        self._warming = self.warmup is not None
        if self._warming:
            self._send(*self.warmup)

    def _send(self, target: str, kwargs: dict) -> None:
        self._job_id = next(self._ids)
        send_json(self._conn, {"id": self._job_id, "target": target, "kwargs": kwargs})

    def start(self) -> None:
        """Start the child (and its warm-up) now rather than at the next job."""
        if not self._alive() or self._jobs >= self.max_jobs:
            self.close()
            self._start()

    def _finish_warmup(self) -> float:
        self._warming = False
        # Trusted code, but a cold compile on a busy CPU can outlast a short job limit.
        limits = self.limits._replace(seconds=max(self.limits.seconds, WARMUP_SECONDS))
        out = self._wait(limits, None, time.monotonic())
        if not out.ok and not self._alive():  # the job then runs cold, on its own clock
            warmup, self.warmup = self.warmup, None
            try:
                self.start()
            finally:
                self.warmup = warmup
        return out.seconds

    def _alive(self) -> bool:
        return self._proc is not None and _exit_code(self._proc.pid) is None

    def _kill(self) -> None:
        if self._proc is not None:
            isolation.kill_tree(self._proc.pid)  # its pid stays ours until it is reaped
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                pass
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    def close(self) -> None:
        if self._alive():
            # Orphans of a job are the worker's (its subreaper) only while it lives.
            isolation.kill_tree(self._proc.pid, below_only=True)
            try:
                send_json(self._conn, None)
                deadline = time.monotonic() + 2
                while time.monotonic() < deadline and self._alive():
                    time.sleep(0.01)
            except (BrokenPipeError, OSError):
                pass
        self._kill()
        _LIVE.discard(self)
        self._close_log()

    def _close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, target: str, kwargs: dict, on_progress: Callable | None = None,
            limits: Limits | None = None) -> Outcome:
        self.start()
        warmup_s = self._finish_warmup() if self._warming else None
        self._jobs += 1
        t0 = time.monotonic()
        self._send(target, kwargs)
        out = self._wait(limits or self.limits, on_progress, t0)
        out.warmup_s = warmup_s
        return out

    def _receive(self):
        """The next message if it is well formed and for the job in hand, else None (a
        message that is not is counted in ``dropped``)."""
        try:
            msg = json.loads(self._conn.recv_bytes(64 << 20))
        except (EOFError, OSError):
            return None
        except ValueError:  # not JSON (a pickle, say): never unpickled, never run
            self.dropped += 1
            return None
        sizes = {"ready": 2, "progress": 3, "result": 3, "error": 4}
        if not (isinstance(msg, list) and msg and sizes.get(msg[0]) == len(msg)
                and (msg[0] == "ready" or msg[1] == self._job_id)):
            self.dropped += 1
            return None
        return msg

    def _wait(self, limits: Limits, on_progress: Callable | None, t0: float) -> Outcome:
        peak, walked = 0.0, t0
        while True:
            stop.check()  # a stop whose KeyboardInterrupt a finalizer swallowed
            elapsed = time.monotonic() - t0
            try:
                ready = self._conn.poll(self.poll_s)
            except (EOFError, OSError):
                ready = False
            if ready:
                msg = self._receive()
                if msg is not None and msg[0] == "ready" and isinstance(msg[1], dict):
                    self.isolation = msg[1]
                    continue
                if msg is not None and msg[0] == "progress" and isinstance(msg[2], dict):
                    if on_progress:
                        on_progress(**msg[2])
                    continue
                if msg is not None and msg[0] == "result":
                    return Outcome(True, value=msg[2], seconds=elapsed)
                if msg is not None and msg[0] == "error":
                    return Outcome(False, kind="error", error=str(msg[2]), trace=str(msg[3]),
                                   seconds=elapsed)
            code = _exit_code(self._proc.pid)
            if code is not None:
                self._kill()
                why = (f"killed by signal {-code} ({signal.Signals(-code).name})"
                       if code and code < 0 else f"exited with status {code}")
                return Outcome(False, kind="crash", error=f"the worker process {why}",
                               trace=_tail(self._log) if self._log else "",
                               seconds=elapsed)
            every_thread = time.monotonic() - walked >= 1.0  # children of XLA's threads too
            walked = time.monotonic() if every_thread else walked
            processes = 1 + len(isolation.descendants(self._proc.pid, every_thread))
            if processes > limits.processes:
                self._kill()
                return Outcome(False, kind="processes", seconds=elapsed,
                               error=f"ran {processes} processes, more than {limits.processes}, "
                                     "and was stopped")
            peak = max(peak, _rss_mb(self._proc.pid))
            if peak > limits.memory_mb:
                self._kill()
                return Outcome(False, kind="memory", seconds=elapsed,
                               error=f"used more than {limits.memory_mb} MB of memory "
                                     f"({peak:.0f} MB resident) and was stopped")
            if elapsed > limits.seconds:
                self._kill()
                return Outcome(False, kind="timeout", seconds=elapsed,
                               error=f"ran longer than {limits.seconds:.0f} s and was stopped")
