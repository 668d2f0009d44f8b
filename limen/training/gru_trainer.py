"""The recurrent trainer (``PPOConfig(network="gru")``): the reference's inner loop on
its recurrent actor-critic (``limen.training.gru``), discrete actions only (the
reference's MuJoCo tasks train Brax's MLP PPO).

The PPO update recomputes the GRU over each environment's whole rollout from the hidden
state the rollout started with, and minibatches are groups of environments (the
reference's ``train.py``); the learning rate, where it anneals, is constant within one
update.

The reference never resets the memory at an episode's end (its GRU runs across the
auto-reset, with the last action and reward as inputs); ``reset_memory`` is that
choice: False is the reference, True zeroes hidden state, previous action and reward
on the first step of every episode, in the rollout and in the recomputation alike.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from limen.core.task import Budget, Task
from limen.training.assemble import Trainer, assemble, update_metrics
from limen.training.config import PPOConfig
from limen.training.distributions import categorical_logp_entropy, categorical_sample
from limen.training.eval_episodes import evaluate_episodes
from limen.training.gru import init_recurrent, recurrent_step, replay_sequence
from limen.training.plan import plan
from limen.training.ppo import gae, optimizer, ppo_loss, run_epochs
from limen.training.rollout import Envs, start_runner, step_envs


def refuse_unsupported(task: Task, budget: Budget, cfg: PPOConfig) -> None:
    """Refuse the settings this trainer does not implement, saying why."""
    if not task.discrete:
        raise ValueError("network 'gru' needs discrete actions: the reference trains its "
                         "MuJoCo tasks with an MLP (use the default network there)")
    if cfg.normalize_obs:
        raise ValueError("network 'gru' does not normalise observations (neither does the "
                         "reference's gridworld trainer): leave normalize_obs unset")
    if cfg.success_rule == "step_fraction" or cfg.rollouts_per_update != 1:
        raise ValueError("network 'gru' supports success_rule task or before_limit and one "
                         "rollout per update")
    if budget.num_envs % cfg.num_minibatches:
        raise ValueError(f"network 'gru' splits the {budget.num_envs} environments into "
                         f"{cfg.num_minibatches} minibatches: num_envs must be a multiple "
                         "of num_minibatches")


def make_gru_trainer(task: Task, phi, reward, obs_dim: int, budget: Budget,
                     cfg: PPOConfig) -> Trainer:
    refuse_unsupported(task, budget, cfg)
    E, T, M, H = budget.num_envs, budget.num_steps, cfg.num_minibatches, cfg.gru_hidden
    steps = plan(budget)
    envs = Envs(task, phi, reward)
    tx = optimizer(cfg, steps.chunks * steps.updates_per_chunk, per_update=True)

    def init_one(key):
        k_net, k_env, key = jax.random.split(key, 3)
        params = init_recurrent(k_net, obs_dim, task.num_actions, cfg)
        return start_runner(envs, params, tx.init(params), k_env, key, E,
                            hidden=jnp.zeros((E, H), jnp.float32),
                            prev_action=jnp.zeros((E,), jnp.int32),
                            prev_reward=jnp.zeros((E,), jnp.float32))

    def env_step(runner, _):
        key, k_act, k_step, k_reset = jax.random.split(runner.key, 4)
        inputs = (runner.obs, runner.prev_action, runner.prev_reward)
        logits, value, hidden = recurrent_step(runner.params, runner.hidden, *inputs)
        action, logp = categorical_sample(k_act, logits)
        runner, out, r, done, stats = step_envs(envs, runner, action, k_step, k_reset)
        memory = (hidden, action, r)
        if cfg.reset_memory:
            keep = 1.0 - done
            memory = (hidden * keep[:, None], jnp.where(out.done, 0, action), r * keep)
        runner = runner._replace(key=key, hidden=memory[0],
                                 prev_action=memory[1].astype(jnp.int32), prev_reward=memory[2])
        return runner, (inputs, action, logp, value, r, done, stats)

    def loss(params, mb):
        h0, (inputs, starts, action, old_logp, old_value, adv, target) = mb
        logits, value = replay_sequence(params, h0, inputs, starts, cfg.reset_memory)
        logp, entropy = categorical_logp_entropy(logits, action)
        return ppo_loss(cfg, logp, entropy, value, old_logp, old_value, adv, target)

    def update(runner, _):
        h0 = runner.hidden
        runner, (inputs, action, logp, value, r, done, stats) = jax.lax.scan(
            env_step, runner, None, T)
        _, last_value, _ = recurrent_step(runner.params, runner.hidden, runner.obs,
                                          runner.prev_action, runner.prev_reward)
        adv, target = gae(value, r, done, last_value, cfg.gamma, cfg.gae_lambda)
        # Step t starts an episode when step t-1 ended one (the rollout's first step: never,
        # its hidden state is h0 as carried).
        starts = jnp.concatenate([jnp.zeros_like(done[:1]), done[:-1]], 0)
        seqs = (inputs, starts, action, logp, value, adv, target)  # (T, E, ...) each

        def minibatches(perm):  # M groups of whole environment sequences, (M, T, E / M, ...)
            group = lambda x: jnp.swapaxes(  # noqa: E731
                x[:, perm].reshape((T, M, E // M) + x.shape[2:]), 0, 1)
            return h0[perm].reshape((M, E // M, H)), jax.tree.map(group, seqs)
        runner, (v_loss, entropy) = run_epochs(cfg, tx, loss, runner, E, minibatches)
        return runner, update_metrics(stats, v_loss, entropy)

    def evaluate(runner, key):
        """Fresh episodes from zero memory, actions sampled (the reference's ``rollout``)."""
        def policy(memory, obs, key):
            h, prev_action, prev_reward = memory
            logits, _, h = recurrent_step(runner.params, h, obs, prev_action, prev_reward)
            return jax.random.categorical(key, logits), (h, prev_action, prev_reward)

        def remember(memory, state, action, next_state):
            return memory[0], action, envs.reward(state, action, next_state)[0]
        n = budget.eval_episodes
        memory = (jnp.zeros((n, H)), jnp.zeros((n,), jnp.int32), jnp.zeros((n,), jnp.float32))
        return evaluate_episodes(envs, cfg, n, key, policy, memory, remember)

    return assemble(task, cfg, budget, steps, init_one, update, evaluate)
