"""A run's graceful stop on SIGTERM or Ctrl-C: workers closed, finished candidates kept.

The handler raises KeyboardInterrupt wherever the main thread is, as Ctrl-C does. Python
prints and drops an exception raised inside a finalizer (a ``__del__``, a weakref
callback), so a signal landing in one would be lost and the run would go on to the end.
The request is therefore also kept here, and the waits that last (a sandboxed job, the
loop between candidates) call :func:`check`.
"""

from __future__ import annotations

import signal
import threading

_asked = threading.Event()


def on_signals(*signums: int) -> None:
    """From now on each of ``signums`` stops this process as Ctrl-C does, and no stop is
    asked for yet (a command run in-process after a stopped one starts clean). A SIGINT
    that was ignored when the process started (a background job) stays ignored."""
    _asked.clear()
    if threading.current_thread() is not threading.main_thread():
        return  # only the main thread may set handlers; its caller stops it

    def stop(signum, frame):
        _asked.set()
        raise KeyboardInterrupt

    for s in signums:
        if s == signal.SIGINT and signal.getsignal(s) is signal.SIG_IGN:
            continue
        signal.signal(s, stop)


def asked() -> bool:
    return _asked.is_set()


def check() -> None:
    """Raise KeyboardInterrupt if a stop was asked for (again, if it was swallowed)."""
    if _asked.is_set():
        raise KeyboardInterrupt
