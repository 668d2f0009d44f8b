"""``--ppo paper``: the reference's inner loop as a trainer preset, and its recurrent net."""

import json
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import TINY

from limen.training.config import PPOConfig, config_for, preset_overrides
from limen.safety.program import Interface, combine
from limen.training.gru import init_recurrent, recurrent_step, replay_sequence
from limen.training.trainer import make_trainer
from limen.core.task import Budget, EnvStep, Task

# A 32-env preset run needs num_envs divisible by its 16 minibatches; TINY has 32.
TINY_FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in {**TINY, "chunks": 2}.items()]


def _counter_task(length=4):
    """Episodes of exactly ``length`` steps; φ is the step count, one-hot."""
    def reset(key):
        return {"t": jnp.int32(0)}

    def step(key, state, action):
        t = state["t"] + 1
        done = t >= length
        return EnvStep({"t": t}, done, done, done.astype(jnp.float32)[None])

    return Task(name="counter", description="", state_doc="", default_observation="",
                default_reward="", reset=reset, step=step,
                success=lambda m, n, last: m[0] > 0, num_actions=3, action_dim=None,
                max_steps=length, budget=Budget(cascade_steps=64, full_steps=64,
                                                cascade_threshold=0.0, seeds=1))


def _observe(state):
    return jax.nn.one_hot(state["t"], 8)


def _reward(state, action, next_state):
    return (action == 0).astype(jnp.float32)


SMALL_GRU = dict(network="gru", encoder_hidden=(8,), gru_hidden=6, action_embed=3,
                 head_hidden=5, num_minibatches=2, update_epochs=1)


@pytest.mark.parametrize("reset", [True, False])
def test_gru_memory_resets_at_episode_ends_only_when_asked(reset):
    task = _counter_task(length=4)
    cfg = PPOConfig(**SMALL_GRU, reset_memory=reset)
    # 8 steps per rollout: every episode ends on the rollout's 4th and 8th step.
    budget = task.budget._replace(num_envs=4, num_steps=8, full_steps=32, chunks=1,
                                  eval_episodes=4)
    trainer = make_trainer(task, _observe, _reward, 8, budget, cfg)
    runner = trainer.init(jax.random.split(jax.random.key(0), 1))
    runner, m = trainer.advance(runner)
    hidden = np.asarray(runner.hidden)
    if reset:  # the next step starts an episode: no memory, no previous action or reward
        assert np.all(hidden == 0.0)
        assert np.all(np.asarray(runner.prev_action) == 0)
        assert np.all(np.asarray(runner.prev_reward) == 0.0)
    else:  # the reference: the GRU runs on across the episode boundary
        assert np.abs(hidden).min() > 0.0
    assert np.all(np.isfinite(np.asarray(m["value_loss"])))


@pytest.mark.parametrize("network", ["mlp", "gru"])
@pytest.mark.parametrize("episode, expected", [(4, 4 + 10.0), (5, 4.0)])
def test_eval_error_averages_the_tasks_episode_error(network, episode, expected):
    """Episodes of ``episode`` steps, the eval 4 steps long: one that ended counts with its
    done metric (4 + 10), one cut off by the eval's end with what it has (4 + 0)."""
    import dataclasses

    task = dataclasses.replace(_counter_task(length=episode), max_steps=4,
                               episode_error=lambda m, n: n + 10.0 * m[0])
    cfg = PPOConfig(**SMALL_GRU) if network == "gru" else PPOConfig(hidden=(8,),
                                                                    num_minibatches=2)
    budget = task.budget._replace(num_envs=4, num_steps=8, full_steps=32, chunks=1,
                                  eval_episodes=4)
    trainer = make_trainer(task, _observe, _reward, 8, budget, cfg)
    _, m = trainer.advance(trainer.init(jax.random.split(jax.random.key(0), 2)))
    np.testing.assert_allclose(np.asarray(m["eval_error"]), [expected, expected])
    np.testing.assert_allclose(np.asarray(m["eval_length"]), [4.0, 4.0])
    plain = make_trainer(_counter_task(length=episode), _observe, _reward, 8, budget, cfg)
    assert "eval_error" not in plain.advance(plain.init(jax.random.split(jax.random.key(0), 1)))[1]


def test_update_replays_the_rollout_it_was_collected_with():
    """The PPO update recomputes the GRU over each env's sequence from the rollout's first
    hidden state, resetting where episodes began: it must give the rollout's own outputs."""
    cfg = PPOConfig(**SMALL_GRU)
    params = init_recurrent(jax.random.key(1), 8, 3, cfg)
    T, B = 6, 3
    obs = jax.random.normal(jax.random.key(2), (T, B, 8))
    prev_a = jax.random.randint(jax.random.key(3), (T, B), 0, 3)
    prev_r = jax.random.normal(jax.random.key(4), (T, B))
    starts = jnp.zeros((T, B)).at[3, 0].set(1.0).at[2, 2].set(1.0)
    h = h0 = jax.random.normal(jax.random.key(5), (B, 6))
    stepped = []
    for t in range(T):  # what the rollout does, one step at a time
        h = jnp.where(starts[t][:, None] > 0, 0.0, h)
        logits, value, h = recurrent_step(params, h, obs[t], prev_a[t], prev_r[t])
        stepped.append((logits, value))
    logits, values = replay_sequence(params, h0, (obs, prev_a, prev_r), starts, True)
    np.testing.assert_allclose(logits, jnp.stack([s[0] for s in stepped]), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(values, jnp.stack([s[1] for s in stepped]), rtol=1e-5, atol=1e-6)
    # Without resets the replay differs exactly where an episode began.
    no_reset, _ = replay_sequence(params, h0, (obs, prev_a, prev_r), starts, False)
    assert not np.allclose(no_reset[3, 0], logits[3, 0]) and np.allclose(no_reset[:2], logits[:2])


def test_presets_are_task_data_with_clear_errors(easy):
    ppo, budget = preset_overrides(easy, "paper")
    cfg = config_for(easy, **ppo)
    assert (cfg.network, cfg.gru_hidden, cfg.action_embed, cfg.head_hidden) == ("gru", 512, 16, 256)
    assert (cfg.update_epochs, cfg.num_minibatches, cfg.lr) == (1, 16, 1e-3)
    assert (budget["num_envs"], budget["num_steps"], budget["eval_episodes"]) == (8192, 16, 50)
    assert budget["full_steps"] % (8192 * 16) == 0  # whole updates, as the reference
    json.dumps(ppo)  # stored in run.json and sent to the worker as JSON
    with pytest.raises(ValueError, match="no trainer preset 'nope'.*paper"):
        preset_overrides(easy, "nope")
    with pytest.raises(ValueError, match="unknown PPO setting"):
        config_for(easy, gru_size=3)
    with pytest.raises(ValueError, match="network must be one of"):
        make_trainer(easy, _observe, _reward, 8, easy.budget, PPOConfig(network="lstm"))


def test_paper_preset_trains_a_gridworld_through_the_cli(tmp_path, easy, monkeypatch, capsys):
    """``limen eval --ppo paper``: the recurrent net and the preset's budget under the
    user's flags reach the trainer (in process, to see them; the sandboxed worker gets
    the same dicts as JSON), and it trains with finite learning curves."""
    import limen.training.evaluate
    from limen.cli import main

    seen = {}
    real = limen.training.evaluate.make_trainer

    def spy(task, phi, reward, obs_dim, budget, cfg, *extra):
        seen.update(cfg=cfg, budget=budget)
        return real(task, phi, reward, obs_dim, budget, cfg, *extra)
    monkeypatch.setattr(limen.training.evaluate, "make_trainer", spy)
    f = tmp_path / "default.py"
    f.write_text(combine(Interface(easy.default_observation, easy.default_reward), "default"))
    assert main(["eval", "--task", "gridworld-easy", "--interface", str(f), "--ppo", "paper",
                 "--no-sandbox", "--json", *TINY_FLAGS]) == 0
    cfg, budget = seen["cfg"], seen["budget"]
    assert cfg.preset == "paper" and cfg.network == "gru" and cfg.reset_memory is False
    assert cfg.success_rule == "before_limit" and cfg.adam_eps == 1e-8
    assert budget.num_envs == TINY["num_envs"] and budget.num_steps == TINY["num_steps"]
    out = json.loads(capsys.readouterr().out.splitlines()[0])
    assert out["ok"] and out["stage"] == "full" and len(out["curves"]) == 2
    for c in out["curves"]:
        for key in ("eval_success", "train_return", "value_loss", "entropy"):
            assert np.all(np.isfinite(c[key])), (key, c[key])
    # Asked to keep the policy (save_policies, a ROS rollout), a recurrent run says it
    # cannot instead of failing the candidate (the same graphs: from the XLA cache).
    kept = limen.training.evaluate.evaluate_interface(
        easy, Interface(easy.default_observation, easy.default_reward), budget, cfg,
        policy_dir=tmp_path / "policy")
    assert kept.ok and kept.policy is None and not (tmp_path / "policy").exists()
    assert any("cannot be exported" in n for n in kept.notes)
    assert main(["evolve", "--task", "gridworld-easy", "--ppo", "nope", "--out",
                 str(tmp_path / "run")]) == 2
    assert "no trainer preset 'nope'" in capsys.readouterr().out


def test_paper_preset_trains_go1_push():
    pytest.importorskip("mujoco")
    from limen.training.evaluate import evaluate_interface
    from limen_tasks import go1_push

    go1 = go1_push.make(max_steps=40)  # short episodes, as tests/test_mujoco.py
    ppo, preset_budget = preset_overrides(go1, "paper")
    cfg = config_for(go1, **ppo)
    assert cfg.hidden == (512, 256, 128) and cfg.rollouts_per_update == 2
    assert cfg.success_rule == "step_fraction"
    assert cfg.clip_eps == 0.3 and not cfg.clip_value and preset_budget["num_steps"] == 20
    budget = go1.budget._replace(**{**preset_budget, "num_envs": 16, "num_steps": 8,
                                    "full_steps": 512, "cascade_steps": 256, "chunks": 2,
                                    "seeds": 1, "eval_episodes": 4, "cascade_threshold": 0.0})
    small = config_for(go1, **{**ppo, "hidden": (32, 32), "critic_hidden": (32, 32)})  # compile
    r = evaluate_interface(go1, Interface(go1.default_observation, go1.default_reward), budget,
                           small)
    assert r.ok and r.stage == "full", r.error
    # Two rollouts of 16 envs x 8 steps per update: 256 steps an update, 2 updates.
    assert r.steps_per_seed == 512 and len(r.curves) == 2
    for c in r.curves:
        assert np.all(np.isfinite(c["value_loss"])) and np.all(np.isfinite(c["entropy"]))
        assert 0.0 <= c["eval_success"][0] <= 1.0  # a fraction of steps, not 0/1
