"""The recurrent trainer (``PPOConfig(network="gru")``): the reference's inner loop.

The actor-critic the reference trains on the gridworlds (its ``limen/nn.py``): the
observation goes through a ReLU MLP, is joined by an embedding of the previous action
and the previous (evolved) reward, and a GRU carries memory; the actor and the critic
are each one tanh layer on the GRU output. The PPO update recomputes the GRU over each
environment's whole rollout from the hidden state the rollout started with, and
minibatches are groups of environments (the reference's ``train.py``).

The reference never resets the memory at an episode's end (its GRU runs across the
auto-reset, with the last action and reward as inputs); ``reset_memory`` is that
choice: False is the reference, True zeroes hidden state, previous action and reward
on the first step of every episode, in the rollout and in the recomputation alike.

Discrete actions only: the reference's MuJoCo tasks train Brax's MLP PPO.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from limen.task import Budget, Task


class RecurrentRunner(NamedTuple):
    params: Any
    opt_state: Any
    env_state: Any
    obs: jax.Array
    key: jax.Array
    ep_return: jax.Array
    ep_metric: jax.Array
    ep_len: jax.Array
    obs_stats: Any  # unused (no normalisation); kept so exports read the same fields
    hidden: jax.Array  # (E, H) GRU state before the next step
    prev_action: jax.Array  # (E,) int32
    prev_reward: jax.Array  # (E,) float32


def _dense(key, n_in, n_out, scale):
    w = jax.nn.initializers.orthogonal(scale)(key, (n_in, n_out), jnp.float32)
    return {"w": w, "b": jnp.zeros((n_out,), jnp.float32)}


def init_recurrent(key, obs_dim: int, num_actions: int, cfg) -> dict:
    """Parameters with the reference's initialisers (orthogonal √2 encoder, Glorot-normal
    input and orthogonal recurrent GRU weights, orthogonal 2 heads, 0.01 / 1 outputs)."""
    ks = iter(jax.random.split(key, 16))
    sizes = (obs_dim, *cfg.encoder_hidden)
    encoder = [_dense(next(ks), a, b, math.sqrt(2.0)) for a, b in zip(sizes[:-1], sizes[1:])]
    h, n_in = cfg.gru_hidden, sizes[-1] + cfg.action_embed + 1
    embed = jax.nn.initializers.variance_scaling(1.0, "fan_in", "normal", out_axis=0)(
        next(ks), (num_actions, cfg.action_embed), jnp.float32)
    gru = {"wi": jax.nn.initializers.glorot_normal()(next(ks), (n_in, 3 * h), jnp.float32),
           "wh": jax.nn.initializers.orthogonal()(next(ks), (h, 3 * h), jnp.float32),
           "bi": jnp.zeros((3 * h,), jnp.float32), "bn": jnp.zeros((h,), jnp.float32)}
    actor = [_dense(next(ks), h, cfg.head_hidden, 2.0), _dense(next(ks), cfg.head_hidden,
                                                              num_actions, 0.01)]
    critic = [_dense(next(ks), h, cfg.head_hidden, 2.0), _dense(next(ks), cfg.head_hidden, 1, 1.0)]
    return {"encoder": encoder, "embed": embed, "gru": gru, "actor": actor, "critic": critic}


def gru_cell(p, h, x):
    """One GRU step (reset gate applied to the recurrent candidate, as the reference)."""
    gi = x @ p["wi"] + p["bi"]
    gh = h @ p["wh"]
    n = h.shape[-1]
    reset = jax.nn.sigmoid(gi[..., :n] + gh[..., :n])
    update = jax.nn.sigmoid(gi[..., n:2 * n] + gh[..., n:2 * n])
    new = jnp.tanh(gi[..., 2 * n:] + reset * (gh[..., 2 * n:] + p["bn"]))
    return (1.0 - update) * new + update * h


def _head(layers, x):
    return jnp.tanh(x @ layers[0]["w"] + layers[0]["b"]) @ layers[1]["w"] + layers[1]["b"]


def recurrent_step(params, h, obs, prev_action, prev_reward):
    """(logits, value, next hidden) for a batch of one step each."""
    x = obs
    for layer in params["encoder"]:
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
    x = jnp.concatenate([x, params["embed"][prev_action], prev_reward[..., None]], -1)
    h = gru_cell(params["gru"], h, x)
    return _head(params["actor"], h), _head(params["critic"], h)[..., 0], h


def replay_sequence(params, h0, inputs, starts, reset: bool):
    """Logits and values over (T, B) sequences from their first hidden state ``h0``;
    with ``reset``, memory is zeroed on steps that start an episode (``starts`` 1)."""
    def body(h, x):
        (obs, prev_a, prev_r), start = x
        if reset:
            h = h * (1.0 - start)[:, None]
        logits, value, h = recurrent_step(params, h, obs, prev_a, prev_r)
        return h, (logits, value)
    _, (logits, values) = jax.lax.scan(body, h0, (inputs, starts))
    return logits, values


def make_recurrent_trainer(task: Task, observe, reward, obs_dim: int, budget: Budget, cfg):
    from limen.training.ppo import (_finite, _tree_where, assemble, episode_step,  # shared parts
                           error_of, gae, plan)

    if not task.discrete:
        raise ValueError("network 'gru' needs discrete actions: the reference trains its "
                         "MuJoCo tasks with an MLP (use the default network there)")
    if cfg.normalize_obs:
        raise ValueError("network 'gru' does not normalise observations (neither does the "
                         "reference's gridworld trainer): leave normalize_obs unset")
    if cfg.success_rule == "step_fraction" or cfg.rollouts_per_update != 1:
        raise ValueError("network 'gru' supports success_rule task or before_limit and one "
                         "rollout per update")
    E, T, M = budget.num_envs, budget.num_steps, cfg.num_minibatches
    if E % M:
        raise ValueError(f"network 'gru' splits the {E} environments into {M} minibatches: "
                         "num_envs must be a multiple of num_minibatches")
    chunks, updates_per_chunk, cascade_chunks = plan(budget)
    total_updates = chunks * updates_per_chunk
    H = cfg.gru_hidden
    v_reset, v_step = jax.vmap(task.reset), jax.vmap(task.step)
    v_obs, v_rew, v_success = jax.vmap(observe), jax.vmap(reward), jax.vmap(task.success)
    episode_error = error_of(task)
    steps_per_update = M * cfg.update_epochs

    def lr(count):  # the reference: linear decay, constant within one update
        if not cfg.anneal_lr:
            return cfg.lr
        return cfg.lr * (1.0 - (count // steps_per_update) / total_updates)
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                     optax.adam(lr, eps=cfg.adam_eps))

    def observe_safe(states):
        obs, bad = _finite(v_obs(states))
        return obs, jnp.any(bad, axis=-1)

    def init_one(key):
        k_net, k_env, key = jax.random.split(key, 3)
        params = init_recurrent(k_net, obs_dim, task.num_actions, cfg)
        env_state = v_reset(jax.random.split(k_env, E))
        obs, _ = observe_safe(env_state)
        zeros = jnp.zeros((E,), jnp.float32)
        return RecurrentRunner(params, tx.init(params), env_state, obs, key, zeros,
                               jnp.zeros((E, task.metric_size), jnp.float32), zeros, None,
                               jnp.zeros((E, H), jnp.float32), jnp.zeros((E,), jnp.int32), zeros)

    def env_step(runner: RecurrentRunner, _):
        key, k_act, k_step, k_reset = jax.random.split(runner.key, 4)
        inputs = (runner.obs, runner.prev_action, runner.prev_reward)
        logits, value, hidden = recurrent_step(runner.params, runner.hidden, *inputs)
        action = jax.random.categorical(k_act, logits)
        logp = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], -1)[:, 0]
        out = v_step(jax.random.split(k_step, E), runner.env_state, action)
        r, r_bad = _finite(v_rew(runner.env_state, action, out.state))
        next_state = _tree_where(out.done, v_reset(jax.random.split(k_reset, E)), out.state)
        next_obs, obs_bad = observe_safe(next_state)
        (ep_return, ep_metric, ep_len), done, stats = episode_step(
            runner, r, out, v_success, obs_bad, r_bad)
        keep = 1.0 - done
        memory = (hidden, action, r)
        if cfg.reset_memory:
            memory = (hidden * keep[:, None], jnp.where(out.done, 0, action), r * keep)
        runner = runner._replace(env_state=next_state, obs=next_obs, key=key,
                                 ep_return=ep_return, ep_metric=ep_metric, ep_len=ep_len,
                                 hidden=memory[0], prev_action=memory[1].astype(jnp.int32),
                                 prev_reward=memory[2])
        return runner, (inputs, action, logp, value, r, done, stats)

    def loss_fn(params, h0, inputs, starts, action, old_logp, old_value, adv, target):
        logits, value = replay_sequence(params, h0, inputs, starts, cfg.reset_memory)
        logp_all = jax.nn.log_softmax(logits)
        logp = jnp.take_along_axis(logp_all, action[..., None], -1)[..., 0]
        entropy = -(jnp.exp(logp_all) * logp_all).sum(-1).mean()
        v_clip = old_value + jnp.clip(value - old_value, -cfg.clip_eps, cfg.clip_eps)
        v_loss = jnp.square(value - target)
        if cfg.clip_value:
            v_loss = jnp.maximum(v_loss, jnp.square(v_clip - target))
        v_loss = 0.5 * v_loss.mean()
        ratio = jnp.exp(logp - old_logp)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv)
        return pg.mean() + cfg.vf_coef * v_loss - cfg.ent_coef * entropy, (v_loss, entropy)

    def update(runner: RecurrentRunner, _):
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

        def epoch(carry, _):
            params, opt_state, key = carry
            key, k_perm = jax.random.split(key)
            perm = jax.random.permutation(k_perm, E)
            group = lambda x: jnp.swapaxes(  # noqa: E731  (T, E) -> (M, T, E / M)
                x[:, perm].reshape((T, M, E // M) + x.shape[2:]), 0, 1)
            mbs = (h0[perm].reshape((M, E // M, H)), jax.tree.map(group, seqs))

            def step(carry, mb):
                params, opt_state = carry
                h, (inp, st, a, lp, v, ad, tg) = mb
                (_, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                    params, h, inp, st, a, lp, v, ad, tg)
                upd, opt_state = tx.update(grads, opt_state, params)
                return (optax.apply_updates(params, upd), opt_state), aux
            (params, opt_state), aux = jax.lax.scan(step, (params, opt_state), mbs)
            return (params, opt_state, key), aux

        key, k_epochs = jax.random.split(runner.key)
        (params, opt_state, _), (v_loss, entropy) = jax.lax.scan(
            epoch, (runner.params, runner.opt_state, k_epochs), None, cfg.update_epochs)
        runner = runner._replace(params=params, opt_state=opt_state, key=key)
        s = stats.sum(0)
        return runner, jnp.concatenate([s[:3], stats[:, 3:].mean(0),
                                        jnp.stack([v_loss.mean(), entropy.mean()])])

    def evaluate(params, key):
        """Fresh episodes from zero memory, actions sampled (the reference's ``rollout``)."""
        n = budget.eval_episodes
        k_reset, key = jax.random.split(key)
        state = v_reset(jax.random.split(k_reset, n))
        obs, _ = observe_safe(state)
        zeros = jnp.zeros((n,), jnp.float32)
        init = (state, obs, key, jnp.zeros((n, H)), jnp.zeros((n,), jnp.int32), zeros,
                jnp.zeros((n, task.metric_size)), zeros, zeros, zeros, zeros, zeros)

        def body(carry, _):
            state, obs, key, h, prev_a, prev_r, metric, length, over, won, ep_len, err = carry
            key, k_act, k_step = jax.random.split(key, 3)
            logits, _, h = recurrent_step(params, h, obs, prev_a, prev_r)
            action = jax.random.categorical(k_act, logits)
            out = v_step(jax.random.split(k_step, n), state, action)
            r, _ = _finite(v_rew(state, action, out.state))
            live = 1.0 - over
            metric = metric + out.metric * live[:, None]
            length = length + live
            ended = out.done.astype(jnp.float32) * live
            won = won + ended * success_rule(metric, length, out.metric)
            ep_len = ep_len + ended * length
            err = err + ended * episode_error(metric, length)
            obs, _ = observe_safe(out.state)
            return (out.state, obs, key, h, action, r, metric, length,
                    jnp.maximum(over, ended), won, ep_len, err), None
        carry, _ = jax.lax.scan(body, init, None, task.max_steps)
        metric, length, over, won, ep_len, err = carry[-6:]
        err = err + (1.0 - over) * episode_error(metric, length)
        return jnp.mean(won), jnp.mean(ep_len + (1.0 - over) * length), jnp.mean(err)

    def success_rule(metric, length, last):
        if cfg.success_rule == "before_limit":  # the reference: ended before the step limit
            return (length < task.max_steps).astype(jnp.float32)
        return v_success(metric, length, last).astype(jnp.float32)

    return assemble(task, cfg, init_one, update, updates_per_chunk,
                    lambda runner, key: evaluate(runner.params, key),
                    chunks, cascade_chunks, updates_per_chunk * E * T)
