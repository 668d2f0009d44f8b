"""A stop signal whose KeyboardInterrupt Python swallowed still stops the run.

Once in a full suite run (2026-12-17), `kill` of `limen evolve` right after its first
candidate was ignored and the run went on to the end: a signal whose handler runs inside
a finalizer raises where Python drops the exception."""

import signal
import time

import pytest

from limen.core import stop
from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.safety.sandbox import Limits, Worker
from limen.core.store import RunStore


@pytest.fixture
def handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    stop.on_signals()  # clears the request for the tests after this one


class SignalledWhileFinalized:
    def __del__(self):
        signal.raise_signal(signal.SIGTERM)  # the handler raises in here; Python drops it


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_stop_lost_in_a_finalizer_ends_the_wait_on_the_job(handlers):
    stop.on_signals(signal.SIGTERM)
    assert not stop.asked()
    obj = SignalledWhileFinalized()
    del obj  # no KeyboardInterrupt reaches this frame
    assert stop.asked()
    with Worker(Limits(seconds=30)) as worker:  # without the check: 30 s, then a timeout
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            worker.run("sandbox_jobs:hang", {})
        assert time.monotonic() - t0 < 10
    stop.on_signals(signal.SIGTERM)  # a new command starts with no stop asked
    assert not stop.asked()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_lost_stop_ends_the_loop_before_the_next_candidate(handlers, tmp_path):
    from conftest import TINY
    evo = Evolution(Settings(task="gridworld-easy", iterations=3, budget=TINY),
                    RunStore(tmp_path / "run"))
    stop.on_signals(signal.SIGTERM)
    SignalledWhileFinalized()  # dropped at once: the stop is asked for and swallowed
    with pytest.raises(KeyboardInterrupt):
        evo.run()
    log = tmp_path / "run" / "candidates.jsonl"
    assert not log.exists() or log.read_text() == ""  # no candidate was started


def test_an_ignored_sigint_stays_ignored(handlers):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a background job of a script starts
    stop.on_signals(signal.SIGINT, signal.SIGTERM)
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, signal.SIG_IGN)
