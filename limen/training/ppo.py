"""PPO's update, the same for both networks: advantages (GAE), the clipped loss, the
optimiser and its learning-rate schedule, and the epochs of minibatch steps.

What differs between the trainers is what a minibatch is (MLP: transitions; GRU: whole
environment sequences, replayed through the memory) and how a network gives the
log-probabilities and values the loss compares: each trainer passes those in.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax


def gae(values, rewards, dones, last_value, gamma, lam):
    """Generalised advantage estimates over a [T, ...] rollout, and the value targets."""
    def body(carry, x):
        adv, next_value = carry
        v, r, d = x
        delta = r + gamma * next_value * (1 - d) - v
        adv = delta + gamma * lam * (1 - d) * adv
        return (adv, v), adv
    _, adv = jax.lax.scan(body, (jnp.zeros_like(last_value), last_value),
                          (values, rewards, dones), reverse=True)
    return adv, adv + values


def ppo_loss(cfg, logp, entropy, value, old_logp, old_value, adv, target):
    """The clipped surrogate, the (clipped, with ``cfg.clip_value``) value loss and the
    entropy bonus, advantages normalised over the minibatch: (total, (value loss, entropy))."""
    v_clip = old_value + jnp.clip(value - old_value, -cfg.clip_eps, cfg.clip_eps)
    v_loss = (value - target) ** 2
    if cfg.clip_value:
        v_loss = jnp.maximum(v_loss, (v_clip - target) ** 2)
    v_loss = 0.5 * v_loss.mean()
    ratio = jnp.exp(logp - old_logp)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv)
    return pg.mean() + cfg.vf_coef * v_loss - cfg.ent_coef * entropy, (v_loss, entropy)


def optimizer(cfg, total_updates: int, per_update: bool):
    """Adam behind global-norm clipping. With ``cfg.anneal_lr`` the rate decays linearly
    to 0 over the run's ``total_updates``: step by step, or held constant within one
    update (``per_update``, the reference's recurrent trainer)."""
    steps_per_update = cfg.update_epochs * cfg.num_minibatches

    def decayed_per_update(count):
        return cfg.lr * (1.0 - (count // steps_per_update) / total_updates)

    rate = cfg.lr
    if cfg.anneal_lr and per_update:
        rate = decayed_per_update
    elif cfg.anneal_lr:
        rate = optax.linear_schedule(cfg.lr, 0.0, total_updates * steps_per_update)
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                       optax.adam(rate, eps=cfg.adam_eps))


def run_epochs(cfg, tx, loss, runner, n: int, minibatches):
    """``cfg.update_epochs`` passes over ``n`` items (transitions, or environments), each
    in a fresh random order, one optimiser step per minibatch.

    ``minibatches(perm)`` gathers the update's data in the order ``perm`` and splits it
    along a new leading axis; ``loss(params, minibatch) -> (total, (value loss,
    entropy))``. Returns the runner with its parameters, optimiser state and key moved
    on, and (value loss, entropy) of every step, (epochs, minibatches) each.
    """
    def step(carry, mb):
        params, opt_state = carry
        (_, aux), grads = jax.value_and_grad(loss, has_aux=True)(params, mb)
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), aux

    def epoch(carry, _):
        params, opt_state, key = carry
        key, k_perm = jax.random.split(key)
        mbs = minibatches(jax.random.permutation(k_perm, n))
        (params, opt_state), aux = jax.lax.scan(step, (params, opt_state), mbs)
        return (params, opt_state, key), aux

    key, k_epochs = jax.random.split(runner.key)
    (params, opt_state, _), aux = jax.lax.scan(
        epoch, (runner.params, runner.opt_state, k_epochs), None, cfg.update_epochs)
    return runner._replace(params=params, opt_state=opt_state, key=key), aux
