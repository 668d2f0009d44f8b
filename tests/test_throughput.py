"""What makes candidates cheaper keeps their results: one worker's cached states give the
checks' verdicts that fresh states give; the three separately compiled graphs train as the
one-graph trainer does; a task file is loaded once per version."""

import os

import jax
import numpy as np
import pytest
import test_program
from conftest import TINY

from limen.training.evaluate import _transitions, check, sample_transitions
from limen.training.config import config_for
from limen.training.trainer import compile_trainer, make_trainer
from limen.safety.program import Interface, Rejected, check_interface
from limen.core.task import load_task, worker_env


def _programs():
    """Every observation program test_program.py holds (hostile and valid), as φ."""
    found = []
    for name in dir(test_program):
        fn = getattr(test_program, name)
        for mark in getattr(fn, "pytestmark", []):
            if mark.name == "parametrize" and mark.args[0].startswith(("src", "body")):
                for case in mark.args[1]:
                    src = case[0] if isinstance(case, tuple) else case
                    if mark.args[0].startswith("body"):
                        src = f"import jax.numpy as jnp\ndef get_observation(state):\n    {src}\n"
                    found.append(src)
    found += [test_program.GOOD_OBS, Interface.from_text(test_program.PAPER_STYLE).observation,
              "import jax.numpy as jnp\ndef get_observation(state):\n"
              "    return jnp.log(state.agent.position.astype(jnp.float32) - 100.0)\n"]
    return found


def _verdict(task, obs, transitions):
    try:
        c = check_interface(Interface(obs, test_program.GOOD_REWARD), task.constants, transitions)
    except Rejected as e:
        return e.stage, e.message
    return "ok", c.obs_dim


def test_cached_states_give_the_verdicts_fresh_states_give(easy):
    programs = _programs()
    assert len(programs) >= 15
    cached = [_verdict(easy, p, lambda: _transitions(easy)) for p in programs]
    fresh = [_verdict(easy, p, lambda: sample_transitions(easy)) for p in programs]
    assert cached == fresh
    stages = {v[0] for v in cached}
    assert {"policy", "shape", "finite", "ok"} <= stages  # the list reaches every verdict
    assert _transitions(easy) is _transitions(easy)  # sampled once per worker


def test_separately_compiled_graphs_train_as_the_one_graph_trainer(easy):
    c = check(easy, Interface(easy.default_observation, easy.default_reward))
    budget = easy.budget._replace(**TINY)
    keys = jax.random.split(jax.random.key(3), budget.seeds)

    def curve(split):
        trainer = make_trainer(easy, c.get_observation, c.compute_reward, c.obs_dim, budget,
                               config_for(easy))
        if not split:
            trainer = trainer._replace(train=None, evaluate=None)
        _, advance, runner, _ = compile_trainer(trainer, keys)
        out = []
        for _ in range(2):
            runner, m = advance(runner)
            out.append({k: np.asarray(v) for k, v in m.items()})
        return out, np.asarray(jax.tree.leaves(runner.params)[0])

    (split, p_split), (one, p_one) = curve(True), curve(False)
    for a, b in zip(split, one):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_allclose(a[k], b[k], rtol=1e-4, atol=1e-5, err_msg=k)
    np.testing.assert_allclose(p_split, p_one, rtol=1e-4, atol=1e-6)


def test_a_task_file_is_loaded_once_per_version(tmp_path):
    src = open(os.path.join(os.path.dirname(__file__), "..", "tasks", "gridworld_easy.py")).read()
    f = tmp_path / "my_task.py"
    f.write_text(src)
    first = load_task(str(f))
    assert load_task(str(f)) is first  # the worker's cached states stay valid
    f.write_text(src + "\n# edited\n")
    assert load_task(str(f)) is not first


def test_workers_share_a_compile_cache_unless_one_is_set(monkeypatch, tmp_path, easy):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("LIMEN_CACHE", str(tmp_path))
    env = worker_env(easy)
    assert env["JAX_COMPILATION_CACHE_DIR"] == str(tmp_path / "xla")
    assert worker_env(easy, {"JAX_COMPILATION_CACHE_DIR": "/x"})["JAX_COMPILATION_CACHE_DIR"] == "/x"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "/y")  # the user's own: inherited as is
    assert "JAX_COMPILATION_CACHE_DIR" not in worker_env(easy)
    # graphs that compile in under JAX's default second are cached too, unless the user
    # set the threshold
    monkeypatch.delenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", raising=False)
    assert worker_env(easy)["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0"
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "2")
    assert "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in worker_env(easy)


COUNT_CACHE_HITS = """
import jax, jax.numpy as jnp
from jax._src import monitoring
events = []
monitoring.register_event_listener(lambda event, **kw: events.append(event))
jax.jit(lambda x: jnp.cumsum(jnp.sin(x)) * 3)(jnp.ones(7)).block_until_ready()
print(events.count("/jax/compilation_cache/cache_hits"))
"""


def test_the_workers_cache_stores_and_serves_entries(monkeypatch, tmp_path, easy):
    # worker_env caps the cache's size, which JAX serves only with filelock installed:
    # without it every read and write failed with a warning and each process compiled anew.
    # The graph compiles in milliseconds: cached only because worker_env lowers JAX's
    # one-second threshold.
    import subprocess
    import sys

    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.delenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", raising=False)
    monkeypatch.setenv("LIMEN_CACHE", str(tmp_path))
    env = {**os.environ, **worker_env(easy)}
    assert env["JAX_COMPILATION_CACHE_MAX_SIZE"]
    runs = [subprocess.run([sys.executable, "-c", COUNT_CACHE_HITS], env=env,
                           capture_output=True, text=True, timeout=120) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    assert not any("Error reading persistent compilation cache" in r.stderr for r in runs)
    assert list((tmp_path / "xla").glob("*-cache")), runs[0].stderr
    assert runs[0].stdout.split() == ["0"] and int(runs[1].stdout) > 0
