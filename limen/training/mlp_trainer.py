"""The MLP trainer (``PPOConfig(network="mlp")``, the default): PPO in the PureJaxRL
style on the MLP actor-critic (``limen.training.mlp``), discrete or continuous actions.

Continuous actions (MuJoCo tasks) add running observation normalisation (statistics
updated after each update's epochs, so a rollout and its loss see the same ones) and the
critic's value of the final state added to the reward where an episode is cut by its
time limit rather than ended. With ``rollouts_per_update`` K > 1, an update trains on K
rollouts in a row as one batch (Brax's PPO).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from limen.core.task import Budget, Task
from limen.training.assemble import Trainer, assemble, update_metrics
from limen.training.config import PPOConfig
from limen.training.eval_episodes import evaluate_episodes
from limen.training.mlp import (ACTIVATIONS, env_action, init_obs_stats, init_policy,
                                logp_entropy, normalize_obs, policy_apply, sample_action,
                                update_obs_stats)
from limen.training.plan import plan
from limen.training.ppo import gae, optimizer, ppo_loss, run_epochs
from limen.training.rollout import Envs, start_runner, step_envs


def make_mlp_trainer(task: Task, phi, reward, obs_dim: int, budget: Budget,
                     cfg: PPOConfig, privileged_dim: int = 0, genes: bool = False) -> Trainer:
    """``privileged_dim`` > 0: ``phi`` returns φ's ``obs_dim`` values and then that many
    privileged ones (robot mode): the critic reads all, the actor φ's alone.

    ``genes``: a genome trainer (limen/genomes/): φ and R take a genome's ``Genes`` as their
    last argument, ``init`` takes ``(keys, genes)`` and each runner carries its own, so one
    compile serves every genome. φ's first ``genes.obs_dim`` values are the genome's, the
    rest zeros (zero inputs: zero gradients), and the first layers start at the scale they
    would have for the genome's own size. A runner whose ``genes.active`` is False is not
    trained or evaluated (where seeds map, it costs nothing)."""
    continuous = not task.discrete
    E, T, K = budget.num_envs, budget.num_steps, cfg.rollouts_per_update
    steps = plan(budget, K)
    batch = E * T * K
    n_act = task.action_dim if continuous else task.num_actions
    act = ACTIVATIONS[cfg.activation]
    norm_on = continuous if cfg.normalize_obs is None else cfg.normalize_obs
    envs = Envs(task, phi, reward)
    tx = optimizer(cfg, steps.chunks * steps.updates_per_chunk, cfg.anneal_per_update)

    full_dim = obs_dim + privileged_dim

    def forward(params, stats, obs):
        """Policy output (logits or Gaussian mean) and value of raw observations."""
        x = normalize_obs(stats, obs) if norm_on else obs
        if not privileged_dim:
            return policy_apply(params, x, act)
        return policy_apply(params, x[..., :obs_dim], act, critic_obs=x)

    def init_one(arg):
        key, g = arg if genes else (arg, None)
        k_net, k_env, key = jax.random.split(key, 3)
        params = init_policy(k_net, obs_dim, n_act, cfg.hidden, cfg.critic_hidden,
                             cfg.init_log_std if continuous else None, critic_dim=full_dim)
        if genes:
            params = genome_scale(params, obs_dim, g.obs_dim)
        return start_runner(envs.with_genes(g), params, tx.init(params), k_env, key, E,
                            obs_stats=init_obs_stats(full_dim), genes=g)

    def env_step(runner, _):
        key, k_act, k_step, k_reset = jax.random.split(runner.key, 4)
        out_pi, value = forward(runner.params, runner.obs_stats, runner.obs)
        action, logp = sample_action(runner.params, out_pi, k_act, continuous)
        bound = envs.with_genes(runner.genes)
        moved, out, r, done, stats = step_envs(bound, runner, env_action(action, continuous),
                                               k_step, k_reset)
        if continuous:  # a time-limit cut is not an end: bootstrap from the final state
            final_obs, _ = bound.observations(out.state)
            _, final_v = forward(runner.params, runner.obs_stats, final_obs)
            cut = out.done & ~out.terminated
            r = r + cfg.gamma * jax.lax.stop_gradient(final_v) * cut
        return moved._replace(key=key), (runner.obs, action, logp, value, r, done, stats)

    def segment(runner, _):
        """One rollout and its advantages (bootstrapped from the state it ends in)."""
        runner, (obs, action, logp, value, r, done, stats) = jax.lax.scan(
            env_step, runner, None, T)
        _, last_value = forward(runner.params, runner.obs_stats, runner.obs)
        adv, target = gae(value, r, done, last_value, cfg.gamma, cfg.gae_lambda)
        return runner, ((obs, action, logp, value, adv, target), stats)

    def collect(runner):
        """K rollouts in a row, each with its own advantages, flat as one batch."""
        if K == 1:
            runner, (data, stats) = segment(runner, None)
        else:
            runner, (data, stats) = jax.lax.scan(segment, runner, None, K)
            stats = stats.reshape((K * T,) + stats.shape[2:])
        lead = 2 if K == 1 else 3  # (T, E) or (K, T, E) leading axes
        return runner, jax.tree.map(lambda x: x.reshape((batch,) + x.shape[lead:]), data), stats

    def loss(params, obs_stats, mb):
        obs, action, old_logp, old_value, adv, target = mb
        out_pi, value = forward(params, obs_stats, obs)
        logp, entropy = logp_entropy(params, out_pi, action, continuous)
        return ppo_loss(cfg, logp, entropy, value, old_logp, old_value, adv, target)

    def update(runner, _):
        runner, data, stats = collect(runner)
        size = batch // cfg.num_minibatches
        minibatches = lambda perm: jax.tree.map(  # noqa: E731
            lambda x: x[perm].reshape((cfg.num_minibatches, size) + x.shape[1:]), data)
        obs_stats = runner.obs_stats  # fixed through the epochs
        runner, (v_loss, entropy) = run_epochs(
            cfg, tx, lambda params, mb: loss(params, obs_stats, mb), runner, batch, minibatches)
        if norm_on:  # after the epochs: the next rollout and its loss share statistics
            runner = runner._replace(obs_stats=update_obs_stats(obs_stats, data[0]))
        return runner, update_metrics(stats, v_loss, entropy)

    sample_eval = (not continuous) if cfg.eval_sample is None else cfg.eval_sample

    def evaluate(runner, key):
        """The current policy (continuous: its mean action, unless ``eval_sample``)."""
        def policy(memory, obs, key):
            out_pi, _ = forward(runner.params, runner.obs_stats, obs)
            action = out_pi  # the Gaussian's mean (discrete: the logits)
            if sample_eval:
                action = sample_action(runner.params, out_pi, key, continuous)[0]
            return env_action(action, continuous), memory
        return evaluate_episodes(envs.with_genes(runner.genes), cfg, budget.eval_episodes, key,
                                 policy)

    return assemble(task, cfg, budget, steps, init_one, update, evaluate, skip_idle=genes)


def genome_scale(params, inputs: int, used):
    """Scale the first layers' rows so that the ``used`` inputs (a genome's, at the front)
    meet weights of the size an orthogonal layer of ``used`` inputs has: its rows have norm
    ``scale * sqrt(min(1, hidden / fan_in))``, and the layer was drawn for ``inputs``."""
    def first(layers):
        w = layers[0]["w"]
        h = w.shape[1]
        ratio = jnp.sqrt(jnp.maximum(inputs, h) / jnp.maximum(used, h).astype(jnp.float32))
        rows = jnp.arange(w.shape[0]) < inputs  # the critic's privileged rows stay as drawn
        return [{**layers[0], "w": w * jnp.where(rows, ratio, 1.0)[:, None]}] + layers[1:]
    return {**params, "actor": first(params["actor"]), "critic": first(params["critic"])}
