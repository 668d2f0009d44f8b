"""The loop records broken candidates as failures and goes on; runs survive SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import TINY

from limen.evolution.evolve import Evolution
from limen.core.results import EvalResult
from limen.core.settings import Settings
from limen.mutators import Proposal
from limen.safety.program import Interface
from limen.core.store import RunStore

GOOD = '''
import jax
import jax.numpy as jnp

def get_observation(state):
    return jnp.concatenate([state.agent.position / 8.0, jax.nn.one_hot(state.agent.direction, 4)])

def compute_reward(state, action, next_state):
    return jnp.where(next_state.agent.pocket[0] == PYRAMID, 1.0, -0.01)
'''
HANG = GOOD.replace("    return jnp.concatenate", "    while True:\n        pass\n    return jnp.concatenate")
HOG = "BIG = [0.0] * (10 ** 9)\n" + GOOD
SYNTAX = "def get_observation(state)\n    return 1\n"
RAISES = "X = {}['missing']\n" + GOOD


class Scripted:
    """A mutator that proposes fixed programs in order (test double for an LLM)."""

    name = "scripted"

    def __init__(self, sources):
        self.sources = list(sources)

    def propose(self, ctx):
        src = self.sources.pop(0)
        if src is None:
            raise RuntimeError("the mutator itself failed")
        return Proposal(Interface.from_text(src), f"scripted #{ctx.iteration}", {})


def test_hanging_and_memory_hungry_candidates_are_contained(tmp_path):
    settings = Settings(task="gridworld-easy", iterations=3, budget=TINY, seconds=20, memory_mb=1200)
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=Scripted([HANG, HOG, None]))
    evo.restore()
    t0 = time.monotonic()
    hang, hog, broken = evo.step(1), evo.step(2), evo.step(3)
    assert time.monotonic() - t0 < 90
    assert (hang["ok"], hang["failure"]) == (False, "timeout") and "20 s" in hang["error"]
    assert (hog["ok"], hog["failure"]) == (False, "memory") and "1200 MB" in hog["error"]
    assert (broken["stage"], broken["failure"]) == ("mutate", "mutator")
    stored = RunStore(tmp_path / "run").load()
    assert [r["failure"] for r in stored] == ["timeout", "memory", "mutator"]
    evo.worker.close()


def test_run_goes_on_past_failures_and_exports_the_best(tmp_path):
    from limen.training.evaluate import check
    from limen.core.task import load_task

    settings = Settings(task="gridworld-easy", iterations=3, budget=TINY, seconds=300)
    seen = []
    evo = Evolution(settings, RunStore(tmp_path / "run"),
                    mutator=Scripted([SYNTAX, RAISES, GOOD]),
                    on_event=lambda kind, **d: seen.append(kind))
    best = evo.run()
    records = RunStore(tmp_path / "run").load()
    assert [r["id"] for r in records] == ["c0000", "c0001", "c0002", "c0003"]
    default, syntax, raises, good = records
    assert default["ok"] and default["obs_dim"] == 98 and default["stage"] == "full"
    assert len(default["per_seed"]) == TINY["seeds"] and len(default["curves"]) == TINY["chunks"]
    assert (syntax["stage"], syntax["failure"]) == ("syntax", "rejected")
    assert raises["stage"] == "load" and "KeyError" in raises["error"]
    assert good["ok"] and good["obs_dim"] == 6 and good["parent"] == "c0000"
    assert best["id"] in ("c0000", "c0003")
    text = (tmp_path / "run" / "best_interface.py").read_text()
    assert f"candidate {best['id']}" in text
    check(load_task("gridworld-easy"), Interface.from_text(text))
    plain = {}  # and outside LIMEN: plain Python, no injected constants
    exec(compile(text, "best_interface.py", "exec"), plain)
    assert callable(plain["get_observation"]) and callable(plain["compute_reward"])
    assert (tmp_path / "run" / "code" / "c0003.py").is_file()
    assert {"resume", "start", "stage", "done"} <= set(seen)


def _tiny_flags():
    return ["--num-envs", str(TINY["num_envs"]), "--num-steps", str(TINY["num_steps"]),
            "--full-steps", str(TINY["full_steps"]), "--cascade-steps", str(TINY["cascade_steps"]),
            "--chunks", str(TINY["chunks"]), "--seeds", "1", "--eval-episodes", "8",
            "--cascade-threshold", "0"]


def start_until_recorded(cmd, env, out, n, timeout=400):
    """Start ``limen evolve`` and return once its run holds ``n`` finished candidates."""
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    log = out / "candidates.jsonl"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.exists() and log.read_text().count("\n") >= n:
            return proc, log
        assert proc.poll() is None, "the run ended before it could be killed"
        time.sleep(0.2)
    raise AssertionError(f"fewer than {n} candidates after {timeout} s")


def test_resume_after_sigkill_loses_and_repeats_nothing(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "limen.cli", "evolve", "--task", "gridworld-easy",
           "--iterations", "4", "--out", str(out), *_tiny_flags()]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc, log = start_until_recorded(cmd, env, out, 2)
    os.killpg(proc.pid, signal.SIGKILL)  # the loop and its worker, mid-candidate
    proc.wait()
    before = [json.loads(line) for line in log.read_text().splitlines()]
    assert 2 <= len(before) < 5
    with open(log, "a") as f:
        f.write('{"id": "c00')  # a torn line, as a kill during a write leaves it

    done = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"resuming: {len(before)} of 5 candidates already evaluated" in done.stdout
    after = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["id"] for r in after] == [f"c{i:04d}" for i in range(5)]
    assert after[:len(before)] == before  # finished candidates kept, not evaluated again
    assert "best success" in done.stdout
    assert not list((out / "pending").glob("*"))  # the killed one's proposal, taken up

    shown = subprocess.run([sys.executable, "-m", "limen.cli", "show", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0 and "c0004" in shown.stdout and "archive" in shown.stdout


def test_a_stopped_candidate_is_taken_up_not_proposed_again(tmp_path):
    """A proposal (an LLM call paid for) survives a stop before its candidate finished:
    the resumed run evaluates that one, with its cost counted once, and asks no more."""
    settings = Settings(task="gridworld-easy", iterations=2, budget=TINY)
    store = RunStore(tmp_path / "run")
    first = Evolution(settings, store, mutator=Scripted([GOOD]))
    first.resume()
    proposed, _ = first.propose(1)
    proposed["meta"] = {"llm": {"cost_usd": 0.25}}  # as an LLM mutator's record says
    store.write_pending("c0001", {"record": proposed})
    first.worker.close()  # stopped here: c0001 trained by no one

    again = Evolution(settings, store, mutator=Scripted([SYNTAX]))
    assert again.resume() == [0, 1, 2]
    record, failed = again.propose(1)
    assert failed is None and record == proposed
    assert again.mutator.sources == [SYNTAX]  # not asked for c0001
    again.finish(record, EvalResult.failed("x", "e", "error"))
    assert store.pending("c0001") is None and again.cost() == 0.25
    again.worker.close()
    assert [r["id"] for r in RunStore(store.root).load()] == ["c0001"]


def test_torn_last_line_is_dropped(tmp_path):
    store = RunStore(tmp_path)
    store.create({"task": "x"})
    store.append({"id": "c0000"})
    with open(store.log, "a") as f:
        f.write('{"id": "c0001", "fitn')
    assert [r["id"] for r in store.load()] == ["c0000"]
    assert store.torn_lines == 1
    store.append({"id": "c0001"})
    assert [r["id"] for r in RunStore(tmp_path).load()] == ["c0000", "c0001"]


def _session(sid: int) -> list[int]:
    """Live processes of session ``sid`` (a zombie waiting for its reaper is not live)."""
    from limen.safety.isolation import stat_fields
    stats = {int(d): stat_fields(int(d)) for d in os.listdir("/proc") if d.isdigit()}
    return [p for p, f in stats.items() if f and f[0] not in ("Z", "X") and int(f[3]) == sid]


def test_sigterm_stops_the_run_as_ctrl_c_does_and_leaves_no_worker(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "limen.cli", "evolve", "--task", "gridworld-easy",
           "--iterations", "4", "--out", str(out), *_tiny_flags()]
    proc, log = start_until_recorded(cmd, {**os.environ, "PYTHONUNBUFFERED": "1"}, out, 1)
    assert len(_session(proc.pid)) >= 2  # the loop and its worker
    proc.terminate()  # the loop alone, as `kill PID` does
    assert proc.wait(60) == 130
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _session(proc.pid):
        time.sleep(0.1)
    assert _session(proc.pid) == []
    assert 1 <= len(log.read_text().splitlines()) < 5


def test_a_bad_setting_fails_where_it_is_made(tmp_path):
    """Mode and fitness when the Settings are built (CLI, ROS node, a resumed run.json);
    the cascade gate, which needs the task, when the task is loaded."""
    import pytest

    with pytest.raises(ValueError, match="unknown evolve mode 'both': joint, reward or obs"):
        Settings(evolve="both")
    with pytest.raises(ValueError, match="unknown fitness 'best': final or robust"):
        Settings(fitness="best")
    gate = Settings(task="gridworld-easy", budget={"cascade_metric": "eval_error"})
    with pytest.raises(ValueError, match="task gridworld-easy defines no episode_error"):
        Evolution(gate, RunStore(tmp_path / "run"), worker=object())
    assert not (tmp_path / "run").exists()
