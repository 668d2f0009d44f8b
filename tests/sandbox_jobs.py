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


def boom(progress=None):
    raise RuntimeError("boom from the job")


def environment(name, progress=None):
    return os.environ.get(name)
