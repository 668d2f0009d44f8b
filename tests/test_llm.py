"""LLM mutation without a network: reply parsing, prices, prompts, and the real
anthropic / openai SDKs against a local server that speaks their wire formats."""

import pytest
from llm_server import MODELS, FakeLLM

from limen.mutators import parse
from limen.mutators.base import MutationContext
from limen.mutators.clients import (DEFAULT_MODELS, AnthropicClient, ClientSettings,
                                    ConfigError, LLMError, OpenAIClient, check_model,
                                    make_client)
from limen.mutators.cost import Prices
from limen.mutators.prompt import Templates, build, scores
from limen.safety.program import Interface

PARENT = Interface("def get_observation(state):\n    return 1\n",
                   "def compute_reward(state, action, next_state):\n    return 0\n")
OBS = "import jax.numpy as jnp\n\ndef get_observation(state):\n    return jnp.zeros(3)\n"
REW = "def compute_reward(state, action, next_state):\n    return 1.0\n"


def test_parse_takes_each_function_from_its_block_and_inherits_the_rest():
    both = f"Idea: two blocks\n```python\n{OBS}```\ntext\n```py\n{REW}```"
    iface, info = parse.interface(both, PARENT)
    assert (iface.observation, iface.reward) == (OBS, REW)
    assert parse.idea(both) == "two blocks"
    only_reward, info = parse.interface(f"```python\n{REW}```", PARENT)
    assert only_reward == Interface(PARENT.observation, REW)
    assert info == {"blocks": 1, "observation": "inherited", "reward": "written"}
    bare, _ = parse.interface(OBS + "\n" + REW, PARENT)  # no fences at all
    assert "jnp.zeros(3)" in bare.observation and "return 1.0" in bare.reward
    one_block, _ = parse.interface(f"```\n{OBS}\n{REW}```", PARENT)
    assert one_block.observation == one_block.reward


def test_parse_keeps_a_broken_block_for_the_checker_and_rejects_code_less_replies():
    broken = "```python\ndef get_observation(state)\n    return 1\n```"
    iface, _ = parse.interface(broken, PARENT)
    assert "def get_observation(state)\n" in iface.observation  # the syntax stage will say why
    later_good = broken + f"\n```python\n{OBS}```"
    assert parse.interface(later_good, PARENT)[0].observation == OBS
    with pytest.raises(parse.NoCode, match="no code defining"):
        parse.interface("You could add the agent's direction. ```json\n{}\n```", PARENT)


def test_prices_match_the_longest_prefix_and_price_tokens(tmp_path):
    p = Prices()
    assert p.lookup(DEFAULT_MODELS["anthropic"]) == (2.0, 10.0)  # Sonnet 5.5's list price
    assert p.lookup("anthropic/claude-sonnet-4-20250514") == (3.0, 15.0)  # the family's
    assert p.cost("gpt-4o-mini", 1_000_000, 1_000_000) == pytest.approx(0.75)
    assert p.cost("gpt-4o", 1_000_000, 0) == pytest.approx(2.5)
    assert p.cost("some-local-model", 10, 10) is None
    own = tmp_path / "prices.toml"
    own.write_text('[models]\n"qwen" = [1.0, 2.0]\n')
    assert Prices(own).cost("Qwen/qwen2.5-coder", 500_000, 250_000) == pytest.approx(1.0)
    assert Prices(own).cost("gpt-4o", 1, 1) is None  # a user's table replaces the built-in
    own.write_text("not toml [")
    with pytest.raises(ValueError, match="price table"):
        Prices(own)


def _record(cid, fitness, curves_success, returns, **kw):
    curves = [{"steps": (i + 1) * 1000, "eval_success": [s, s], "train_return": [r, r],
               "entropy": [1.5 - 0.1 * i, 1.5 - 0.1 * i]}
              for i, (s, r) in enumerate(zip(curves_success, returns))]
    return {"id": cid, "ok": True, "fitness": fitness, "per_seed": [fitness, fitness],
            "obs_dim": 3, "reward_nodes": 9, "curves": curves, "passed_cascade": True,
            "observation": OBS, "reward": REW, "note": f"note of {cid}", **kw}


def test_prompt_holds_task_parent_scores_top_diverse_and_failure_traces(medium, tmp_path):
    parent = _record("c0004", 0.0, [0.0, 0.0, 0.01], [0.1, 2.0, 5.0])
    top = [_record("c0002", 0.9, [0.2, 0.6, 0.9], [0.2, 0.5, 0.9])]
    failed = {"id": "c0005", "ok": False, "stage": "jit", "error": "TracerBoolConversionError",
              "trace": "Traceback ...\n  if state.agent.pocket[0] == 1:\nTracerBoolConversionError",
              "observation": OBS, "reward": REW}
    ctx = MutationContext(medium, parent, top, [_record("c0003", 0.5, [0.5], [1.0])], [failed])
    system, user = build(ctx, Templates(), "joint")
    assert "jax.numpy" in system and "YELLOW" in system  # imports and task constants
    for text in (medium.name, medium.state_doc.strip()[:80], "c0004", "c0002", "c0003",
                 "failed at stage `jit`", "if state.agent.pocket[0] == 1:",
                 "success 0.900", "0.20 0.60 0.90", "can be earned without succeeding"):
        assert text in user, text
    _, reward_only = build(ctx, Templates(), "reward")
    assert "Only the reward is evolved" in reward_only and "`compute_reward`." in reward_only
    _, iid = build(ctx, Templates(), "joint", iid=True)
    assert "from scratch" in iid and "success 0.000" not in iid  # no feedback
    (tmp_path / "mode_joint.md").write_text("Make it better, $task_name!")
    assert "Make it better, $task_name!" not in build(ctx, Templates(tmp_path), "joint")[1]
    assert "Make it better, " in build(ctx, Templates(tmp_path), "joint")[1]
    with pytest.raises(ValueError, match="prompt directory"):
        Templates(tmp_path / "missing")
    assert scores(failed).startswith("failed at stage jit")
    assert "mean error" not in scores(parent)  # a gridworld measures none
    for c, e in zip(parent["curves"], (0.31, 0.052, 0.0187)):
        c["eval_error"] = [e, e]
    assert "mean error by checkpoint (the task's distance from success, lower is better): " \
        "0.31 0.052 0.0187" in scores(parent)


def _client(cls, url, **kw):
    s = ClientSettings(model=kw.pop("model", "claude-sonnet-5-5"), base_url=url,
                       timeout=kw.pop("timeout", 0.5), max_retries=kw.pop("retries", 1), **kw)
    return cls(s, "test-key")


@pytest.mark.parametrize("cls,suffix", [(AnthropicClient, ""), (OpenAIClient, "/v1")])
def test_clients_retry_rate_limits_and_report_what_went_wrong(cls, suffix):
    with FakeLLM([("status", 429), ("ok", "reply text")]) as llm:
        c = _client(cls, llm.url + suffix)
        r = c.complete("the system", "the prompt")
        assert r.text == "reply text" and r.input_tokens > 0 and r.output_tokens > 0
        assert len(llm.requests) == 2  # the 429 was retried by the SDK
        body = llm.requests[-1]["body"]
        assert body["model"] == "claude-sonnet-5-5" and "the prompt" in str(body["messages"])
        assert body["max_tokens"] == (16000 if cls is AnthropicClient else 4096)  # thinking room
        assert "the system" in str(body.get("system", body["messages"]))
        cases = [(("status", 500), "HTTP 500", False), (("status", 401), "rejected the API key",
                                                         True),
                 (("status", 404), "no such model", True), (("slow", 1.5, "late"), "timeout",
                                                             False),
                 (("malformed",), "malformed reply", False)]
        for step, message, fatal in cases:
            llm.script.push(step)
            with pytest.raises(LLMError, match=message) as e:
                c.complete("s", "p")
            assert e.value.fatal is fatal
    unreachable = _client(cls, "http://127.0.0.1:9" + suffix, retries=0)
    with pytest.raises(LLMError, match="cannot reach"):
        unreachable.complete("s", "p")


def test_missing_key_or_model_is_a_config_error(monkeypatch):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(ConfigError, match="ANTHROPIC_API_KEY"):
        make_client(ClientSettings(provider="anthropic"))
    with pytest.raises(ConfigError, match="needs --model"):
        make_client(ClientSettings(provider="openai"))
    with pytest.raises(ConfigError, match="OPENAI_API_KEY"):
        make_client(ClientSettings(provider="openai", model="gpt-4o"))
    local = make_client(ClientSettings(provider="openai", model="qwen", base_url="http://x/v1"))
    assert local.s.model == "qwen"  # a local server needs no key
    monkeypatch.setenv("MY_KEY", "k")
    assert make_client(ClientSettings(provider="anthropic", api_key_env="MY_KEY")).s.model \
        == "claude-sonnet-5-5"


@pytest.mark.parametrize("cls,suffix", [(AnthropicClient, ""), (OpenAIClient, "/v1")])
def test_the_model_is_checked_against_the_endpoints_model_list(cls, suffix):
    with FakeLLM() as llm:
        check_model(_client(cls, llm.url + suffix))  # listed: nothing to say
        with pytest.raises(ConfigError, match="has no model 'claude-sonnet-4-0'") as e:
            check_model(_client(cls, llm.url + suffix, model="claude-sonnet-4-0"))
        assert all(m in str(e.value) for m in MODELS) and "--model" in str(e.value)
        assert llm.model_requests and not llm.requests  # asked the list, sent no prompt
    with FakeLLM(models=None) as llm:  # no models route: not a reason to stop
        check_model(_client(cls, llm.url + suffix, model="anything"))
        assert llm.model_requests
    with pytest.raises(ConfigError, match="cannot reach"):
        check_model(_client(cls, "http://127.0.0.1:9" + suffix, retries=0))


def test_an_ollama_model_without_its_tag_matches_the_listed_latest():
    with FakeLLM(models=["qwen2.5-coder:latest"]) as llm:
        check_model(_client(OpenAIClient, llm.url + "/v1", model="qwen2.5-coder"))
        with pytest.raises(ConfigError, match="qwen2.5-coder:latest"):
            check_model(_client(OpenAIClient, llm.url + "/v1", model="qwen3"))
