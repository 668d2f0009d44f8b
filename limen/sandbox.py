"""Run untrusted work in a child process under a wall-clock and a memory limit.

A :class:`Worker` keeps one child alive across jobs (JAX imports once), watches
its resident memory and elapsed time from the parent, and kills it with SIGKILL
when either limit is passed. A job that hangs, runs out of memory, segfaults or
raises comes back as an :class:`Outcome` with ``ok=False``; the caller goes on.
The next job starts a fresh child.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import signal
import tempfile
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple


class Limits(NamedTuple):
    seconds: float = 900.0
    memory_mb: int = 8192


@dataclass
class Outcome:
    ok: bool
    value: Any = None
    kind: str = ""  # "", "error", "timeout", "memory", "crash"
    error: str = ""
    trace: str = ""
    seconds: float = 0.0


def _child_main(conn, log_path: str, env: dict | None = None) -> None:
    import faulthandler
    import resource

    os.environ.update(env or {})  # before any job imports JAX: e.g. CUDA_VISIBLE_DEVICES
    log = open(log_path, "a", buffering=1)
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    faulthandler.enable(log)
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 << 20, 64 << 20))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        target, kwargs = job
        try:
            module, name = target.rsplit(":", 1)
            fn = getattr(importlib.import_module(module), name)
            value = fn(**kwargs, progress=lambda **msg: conn.send(("progress", msg)))
            conn.send(("result", value))
        except BaseException as e:  # the job's failure is data for the parent
            conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc()[-4000:]))


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0.0


def _tail(path: str, n: int = 3000) -> str:
    try:
        with open(path, errors="replace") as f:
            return f.read()[-n:]
    except OSError:
        return ""


class Worker:
    """One sandboxed child process that runs jobs given as ``"module:function"``."""

    def __init__(self, limits: Limits = Limits(), max_jobs: int = 25, poll_s: float = 0.05,
                 env: dict | None = None):
        self.limits = limits
        self.env = dict(env or {})  # extra environment of the child (its GPU, threads)
        self.max_jobs = max_jobs
        self.poll_s = poll_s
        self._proc = None
        self._conn = None
        self._jobs = 0
        self._log = None

    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        fd, self._log = tempfile.mkstemp(prefix="limen-worker-", suffix=".log")
        os.close(fd)
        self._proc = ctx.Process(target=_child_main, args=(child, self._log, self.env),
                                 daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent
        self._jobs = 0

    def _kill(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            os.kill(self._proc.pid, signal.SIGKILL)
        if self._proc is not None:
            self._proc.join(5)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    def close(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            try:
                self._conn.send(None)
                self._proc.join(2)
            except (BrokenPipeError, OSError):
                pass
        self._kill()
        if self._log:
            try:
                os.unlink(self._log)
            except OSError:
                pass
            self._log = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(self, target: str, kwargs: dict, on_progress: Callable | None = None,
            limits: Limits | None = None) -> Outcome:
        limits = limits or self.limits
        if self._proc is None or not self._proc.is_alive() or self._jobs >= self.max_jobs:
            self.close()
            self._start()
        self._jobs += 1
        t0 = time.monotonic()
        self._conn.send((target, kwargs))
        peak = 0.0
        while True:
            elapsed = time.monotonic() - t0
            try:
                ready = self._conn.poll(self.poll_s)
            except (EOFError, OSError):
                ready = False
            if ready:
                try:
                    msg = self._conn.recv()
                except (EOFError, OSError):
                    msg = None
                if msg is not None and msg[0] == "progress":
                    if on_progress:
                        on_progress(**msg[1])
                    continue
                if msg is not None and msg[0] == "result":
                    return Outcome(True, value=msg[1], seconds=elapsed)
                if msg is not None and msg[0] == "error":
                    return Outcome(False, kind="error", error=msg[1], trace=msg[2],
                                   seconds=elapsed)
            if not self._proc.is_alive():
                code = self._proc.exitcode
                self._kill()
                why = (f"killed by signal {-code} ({signal.Signals(-code).name})" if code and code < 0
                       else f"exited with status {code}")
                return Outcome(False, kind="crash", error=f"the worker process {why}",
                               trace=_tail(self._log)[-3000:] if self._log else "",
                               seconds=elapsed)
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
