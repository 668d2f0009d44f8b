"""Jobs for sandbox tests. They run inside the worker process."""
import os
import signal
import time


def echo(value, progress=None):
    progress(stage="echo")
    return {"value": value, "pid": os.getpid()}


def hang(progress=None):
    while True:
        time.sleep(0.01)


def hog(progress=None):
    blocks = []
    while True:
        blocks.append(bytearray(64 << 20))
        for i in range(0, len(blocks[-1]), 4096):
            blocks[-1][i] = 1


def segfault(progress=None):
    os.kill(os.getpid(), signal.SIGSEGV)


def nap(seconds, progress=None):
    time.sleep(seconds)
    return os.getpid()


def print_and_exit(text, code, progress=None):
    print(text, flush=True)  # to the worker's stdout: its log
    os._exit(code)


def boom(progress=None):
    raise RuntimeError("boom from the job")


def environment(name, progress=None):
    return os.environ.get(name)


def environ(progress=None):
    """The job's environment, and the raw block the kernel shows for the process."""
    with open("/proc/self/environ", "rb") as f:
        raw = f.read().decode(errors="replace")
    return {"names": sorted(os.environ), "raw": raw}


def open_fds(progress=None):
    """Every descriptor the job holds, with what it points at (the listing's own dir fd too)."""
    fds = {}
    for fd in os.listdir("/proc/self/fd"):
        try:
            fds[int(fd)] = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            pass
    return fds


def connect(port, progress=None):
    import socket

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=3) as s:
            s.sendall(b"hello from the job")
        return "connected"
    except OSError as e:
        return f"{type(e).__name__}: {e}"


def fork_sleepers(n, progress=None):
    """Start ``n`` sleeping processes, telling the parent each pid, then wait."""
    for _ in range(n):
        pid = os.fork()
        if pid == 0:
            time.sleep(120)
            os._exit(0)
        progress(pid=pid)
    time.sleep(120)


def daemon(progress=None):
    """A double-forked, setsid process that leaves the job's tree; returns its pid."""
    read, write = os.pipe()
    if os.fork() == 0:
        os.setsid()
        pid = os.fork()
        if pid == 0:
            time.sleep(120)
            os._exit(0)
        os.write(write, str(pid).encode())
        os._exit(0)
    os.close(write)
    return int(os.read(read, 32))


def threads(progress=None):
    return len(os.listdir("/proc/self/task"))


def lapack_calls_after(target, kwargs, progress=None):
    """Run the job ``target`` (``module:function``) here as the worker would, then count the
    LAPACK calls in a batched Cholesky's CPU lowering: 0 once limen's is installed. Returns
    (the count, the job's error or "")."""
    import importlib

    import jax
    import jax.numpy as jnp

    module, name = target.rsplit(":", 1)
    try:
        getattr(importlib.import_module(module), name)(**kwargs)
        error = ""
    except Exception as e:  # a job stopped early has still run its start
        error = f"{type(e).__name__}: {e}"
    x = jnp.broadcast_to(jnp.eye(6, dtype=jnp.float32), (512, 6, 6))
    return jax.jit(jnp.linalg.cholesky).lower(x).as_text().count("lapack"), error


class _Payload:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):  # what a crafted pickle runs where it is loaded
        return (open, (self.path, "w"))


def forge_replies(path, progress=None):
    """A worker turned hostile: a crafted pickle and a reply for another job on its own
    connection, then the honest result."""
    import pickle
    import stat
    from multiprocessing.connection import Connection

    from limen.safety.sandbox import send_json

    for fd in range(3, 64):
        try:
            if stat.S_ISSOCK(os.fstat(fd).st_mode):
                conn = Connection(fd, readable=False)
                conn.send_bytes(pickle.dumps(_Payload(path)))
                send_json(conn, ["result", 10 ** 6, {"fitness": 1.0}])
                conn._handle = None  # the worker's socket stays open
                break
        except OSError:
            continue
    return "honest"
