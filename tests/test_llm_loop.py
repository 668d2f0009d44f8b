"""The evolution loop on an LLM mutator served by a local fake API: it survives every
kind of bad reply, records prompts and replies, counts cost, stops cleanly, and a
recorded run replays to the same archive."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import TINY
from llm_server import MODELS, FakeLLM

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.mutators import make_mutator
from limen.mutators.clients import ClientSettings
from limen.mutators.cost import Prices
from limen.core.store import RunStore

BOTH = '''Idea: position, direction and pocket; reward holding the pyramid.

```python
import jax
import jax.numpy as jnp

SCALE = 8.0

def _direction(state):
    return jax.nn.one_hot(state.agent.direction, 4)

def get_observation(state):
    return jnp.concatenate([state.agent.position / SCALE, _direction(state),
                            jnp.asarray([state.agent.pocket[0] == PYRAMID], jnp.float32)])
```

```python
import jax.numpy as jnp

def compute_reward(state, action, next_state):
    return jnp.where(next_state.agent.pocket[0] == PYRAMID, 1.0, -0.01)
```
'''
REWARD_ONLY = '''Idea: a smaller step penalty.
```python
import jax.numpy as jnp

def compute_reward(state, action, next_state):
    return jnp.where(next_state.agent.pocket[0] == PYRAMID, 1.0, -0.001)
```
'''
CODELESS = "Idea: add the agent's direction to the observation. That should help a lot."


def _evolution(root, url, mutator="anthropic", **kw):
    llm = kw.pop("llm", {"base_url": url, "timeout": 0.5, "max_retries": 1})
    settings = Settings(task="gridworld-easy", mutator=mutator, budget=TINY, seconds=300,
                        memory_mb=4000, llm=llm, **kw)
    os.environ.setdefault("ANTHROPIC_API_KEY", "test-key")
    return Evolution(settings, RunStore(root))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("llm") / "run"
    script = [("status", 429), ("ok", BOTH),  # 1: rate limited, then answered
              ("status", 500), ("status", 500),  # 2: server error after the retry
              ("slow", 1.5, BOTH), ("slow", 1.5, BOTH),  # 3: timeout after the retry
              ("malformed",),  # 4: not JSON
              ("ok", CODELESS),  # 5: prose, no code
              ("ok", REWARD_ONLY)]  # 6: only R; φ is inherited from the parent
    with FakeLLM(script) as llm:
        evo = _evolution(root, llm.url, iterations=6, max_mutator_failures=5)
        evo.run()
        requests = list(llm.requests)
    return root, evo, requests


def test_the_loop_survives_each_bad_reply_and_records_it(recorded):
    root, evo, requests = recorded
    by_id = {r["id"]: r for r in evo.records}
    assert list(by_id) == [f"c{i:04d}" for i in range(7)] and evo.stopped is None
    assert len(requests) == 9
    assert by_id["c0001"]["ok"] and by_id["c0001"]["obs_dim"] == 7
    for cid, message in [("c0002", "HTTP 500"), ("c0003", "timeout"),
                         ("c0004", "malformed reply"), ("c0005", "no code defining")]:
        r = by_id[cid]
        assert (r["ok"], r["stage"], r["failure"]) == (False, "mutate", "mutator"), cid
        assert message in r["error"], (cid, r["error"])
    last = by_id["c0006"]
    parent = by_id[last["parent"]]
    assert last["ok"] and last["observation"] == parent["observation"]  # inherited
    assert "-0.001" in last["reward"] and last["note"] == "a smaller step penalty."
    assert last["meta"]["parsed"] == {"blocks": 1, "observation": "inherited",
                                      "reward": "written"}


def test_prompts_and_replies_are_stored_with_tokens_and_cost(recorded):
    root, evo, _ = recorded
    files = sorted(p.name for p in (root / "llm").iterdir())
    assert files == [f"c{i:04d}.json" for i in range(1, 7)]
    t1 = json.loads((root / "llm" / "c0001.json").read_text())
    assert t1["reply"] == BOTH and t1["parent"] == "c0000" and "gridworld-easy" in t1["prompt"]
    assert "error" in json.loads((root / "llm" / "c0002.json").read_text())
    later = json.loads((root / "llm" / "c0003.json").read_text())["prompt"]
    assert "c0002 failed at stage `mutate`" in later and "HTTP 500" in later  # failure trace
    six = json.loads((root / "llm" / "c0006.json").read_text())["prompt"]
    assert "### c0000" in six and "### c0001" in six  # parent and top performer, with code
    llm = evo.records[1]["meta"]["llm"]
    expected = Prices().cost("claude-sonnet-5-5", llm["input_tokens"], llm["output_tokens"])
    assert llm["cost_usd"] == pytest.approx(expected) and expected > 0
    assert evo.cost() == pytest.approx(sum(
        (r.get("meta") or {}).get("llm", {}).get("cost_usd", 0) for r in evo.records))


def test_a_recorded_run_replays_to_the_same_archive(recorded, tmp_path):
    root, evo, _ = recorded
    replay = Evolution(Settings(task="gridworld-easy", mutator="replay", replay=str(root),
                                iterations=6, budget=TINY, seconds=300, memory_mb=4000,
                                max_mutator_failures=5), RunStore(tmp_path / "replay"))
    replay.run()
    key = lambda rs: [(r["id"], r["parent"], r["ok"], r["stage"], r.get("fitness"),
                       r.get("per_seed"), r["observation"], r["reward"]) for r in rs]
    assert key(replay.records) == key(evo.records)
    assert {c: e["id"] for c, e in replay.archive.cells.items()} == \
        {c: e["id"] for c, e in evo.archive.cells.items()}
    assert not any(r.get("meta", {}).get("diverged") for r in replay.records)


def _seeded(recorded, root, **settings):
    """A new run that already holds the recorded run's evaluated default (no retraining)."""
    src, evo, _ = recorded
    store = RunStore(root)
    store.create({"task": "gridworld-easy"})
    store.append(evo.records[0])
    return store


def test_cost_limit_and_repeated_failures_stop_the_run_cleanly(recorded, tmp_path):
    with FakeLLM([("ok", CODELESS)]) as llm:
        _seeded(recorded, tmp_path / "cost")
        evo = _evolution(tmp_path / "cost", llm.url, iterations=5, max_cost=1e-9)
        evo.run()
        assert len(evo.records) == 2 and "cost limit" in evo.stopped
        _seeded(recorded, tmp_path / "streak")
        evo = _evolution(tmp_path / "streak", llm.url, iterations=5, max_mutator_failures=2)
        evo.run()
        assert len(evo.records) == 3 and "2 failed mutations in a row" in evo.stopped
        assert len(llm.requests) == 3
        llm.script.push(("status", 401))
        _seeded(recorded, tmp_path / "key")
        evo = _evolution(tmp_path / "key", llm.url, iterations=5)
        evo.run()
        assert len(evo.records) == 2 and "rejected the API key" in evo.stopped


def test_the_loop_survives_an_openai_compatible_endpoint_too(recorded, tmp_path):
    script = [("status", 500), ("status", 500), ("malformed",), ("ok", CODELESS)]
    with FakeLLM(script) as llm:
        _seeded(recorded, tmp_path / "oai")
        evo = _evolution(tmp_path / "oai", llm.url + "/v1", mutator="openai", iterations=3,
                         max_mutator_failures=5, llm={"base_url": llm.url + "/v1",
                                                      "model": "gpt-4o-mini", "timeout": 0.5,
                                                      "max_retries": 1})
        evo.run()
        paths = {r["path"] for r in llm.requests}
    errors = [r["error"] for r in evo.records[1:]]
    assert len(errors) == 3 and paths == {"/v1/chat/completions"} and evo.stopped is None
    assert "HTTP 500" in errors[0] and "malformed reply" in errors[1] and "no code" in errors[2]
    assert evo.records[3]["meta"]["llm"]["cost_usd"] > 0  # gpt-4o-mini is in the table


def test_iid_sends_the_same_prompt_every_time(recorded, tmp_path):
    with FakeLLM([("ok", CODELESS)]) as llm:
        _seeded(recorded, tmp_path / "iid")
        evo = _evolution(tmp_path / "iid", llm.url, iterations=3, iid=True)
        evo.run()
    prompts = {json.loads((tmp_path / "iid" / "llm" / f"c000{i}.json").read_text())["prompt"]
               for i in (1, 2, 3)}
    assert len(prompts) == 1 and "from scratch" in prompts.pop()


@pytest.mark.parametrize("mode", ["reward", "obs"])
def test_single_program_modes_keep_the_other_program_default(recorded, tmp_path, mode):
    # The evolved side of the reply is broken on purpose: the syntax check rejects it in
    # the parent process, so this shows what the loop sends without a training run.
    broken = BOTH.replace("def compute_reward(state, action, next_state):",
                          "def compute_reward(state, action, next_state)") \
        if mode == "reward" else BOTH.replace("def get_observation(state):",
                                              "def get_observation(state)")
    with FakeLLM([("ok", broken)]) as llm:
        _seeded(recorded, tmp_path / mode)
        evo = _evolution(tmp_path / mode, llm.url, iterations=1, evolve=mode)
        evo.run()
        prompt = json.loads((tmp_path / mode / "llm" / "c0001.json").read_text())["prompt"]
    r, task = evo.records[1], evo.task
    assert (r["ok"], r["stage"]) == (False, "syntax")
    if mode == "reward":
        assert r["observation"] == task.default_observation and "-0.01" in r["reward"]
        assert "Only the reward is evolved" in prompt
    else:
        assert r["reward"] == task.default_reward and "SCALE" in r["observation"]
        assert "Only the observation is evolved" in prompt


def test_cli_without_a_key_fails_fast_and_writes_nothing(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ANTHROPIC_API_KEY"}
    p = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--mutator", "anthropic",
                        "--out", str(tmp_path / "run")], env=env, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and "ANTHROPIC_API_KEY" in p.stdout + p.stderr
    assert not (tmp_path / "run" / "candidates.jsonl").exists()


@pytest.mark.parametrize("provider", ["anthropic", "openai"])
def test_cli_with_an_unknown_model_stops_before_anything_runs(tmp_path, provider):
    with FakeLLM([("ok", BOTH)]) as llm:
        url = llm.url + ("/v1" if provider == "openai" else "")
        env = {**os.environ, "ANTHROPIC_API_KEY": "test-key"}
        p = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--mutator", provider,
                            "--base-url", url, "--model", "claude-sonnet-4-0",
                            "--llm-retries", "0", "--out", str(tmp_path / "run")], env=env,
                           capture_output=True, text=True, timeout=300)
        asked, prompted = list(llm.model_requests), list(llm.requests)
    out = " ".join((p.stdout + p.stderr).split())  # rich wraps long lines
    assert p.returncode == 2 and "has no model 'claude-sonnet-4-0'" in out, out
    assert all(m in out for m in MODELS) and asked and not prompted
    assert not (tmp_path / "run").exists()  # no run.json, no candidate, no code file


@pytest.mark.parametrize("models", [MODELS, None], ids=["listed", "no-models-route"])
@pytest.mark.parametrize("provider", ["anthropic", "openai"])
def test_a_listed_model_or_an_endpoint_without_a_list_runs(recorded, tmp_path, provider,
                                                          models):
    with FakeLLM([("ok", CODELESS)], models=models) as llm:
        url = llm.url + ("/v1" if provider == "openai" else "")
        _seeded(recorded, tmp_path / "run")
        evo = _evolution(tmp_path / "run", url, mutator=provider, iterations=1,
                         llm={"base_url": url, "model": "gpt-4o-mini" if provider == "openai"
                              else None, "timeout": 0.5, "max_retries": 0})
        evo.run()
        asked, prompted = list(llm.model_requests), list(llm.requests)
    assert asked and asked[0]["path"].startswith("/v1/models")
    assert len(prompted) == 1 and len(evo.records) == 2  # the mutation was asked for
    assert "no code defining" in evo.records[1]["error"]


def test_prompt_command_prints_the_next_prompt(recorded, capsys):
    from limen.cli import main

    root, evo, _ = recorded
    assert main(["prompt", str(root)]) == 0
    out = capsys.readouterr().out
    assert "=== user (iteration 7, parent c00" in out and "## Recent failures" in out
    assert "c0005 failed at stage `mutate`" in out  # the code-less reply, as feedback
