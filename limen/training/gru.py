"""The reference's recurrent actor-critic (its ``limen/nn.py``), for the gridworlds.

φ goes through a ReLU MLP, is joined by an embedding of the previous action and the
previous (evolved) reward, and a GRU carries memory; the actor and the critic are each
one tanh layer on the GRU output. Discrete actions only.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from limen.training.mlp import dense_init, mlp


def init_recurrent(key, obs_dim: int, num_actions: int, cfg) -> dict:
    """Parameters with the reference's initialisers (orthogonal √2 encoder, Glorot-normal
    input and orthogonal recurrent GRU weights, orthogonal 2 heads, 0.01 / 1 outputs)."""
    ks = iter(jax.random.split(key, 16))
    sizes = (obs_dim, *cfg.encoder_hidden)
    encoder = [dense_init(next(ks), a, b, math.sqrt(2.0)) for a, b in zip(sizes[:-1], sizes[1:])]
    h, n_in = cfg.gru_hidden, sizes[-1] + cfg.action_embed + 1
    embed = jax.nn.initializers.variance_scaling(1.0, "fan_in", "normal", out_axis=0)(
        next(ks), (num_actions, cfg.action_embed), jnp.float32)
    gru = {"wi": jax.nn.initializers.glorot_normal()(next(ks), (n_in, 3 * h), jnp.float32),
           "wh": jax.nn.initializers.orthogonal()(next(ks), (h, 3 * h), jnp.float32),
           "bi": jnp.zeros((3 * h,), jnp.float32), "bn": jnp.zeros((h,), jnp.float32)}
    actor = [dense_init(next(ks), h, cfg.head_hidden, 2.0),
             dense_init(next(ks), cfg.head_hidden, num_actions, 0.01)]
    critic = [dense_init(next(ks), h, cfg.head_hidden, 2.0),
              dense_init(next(ks), cfg.head_hidden, 1, 1.0)]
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


def recurrent_step(params, h, obs, prev_action, prev_reward):
    """(logits, value, next hidden) for a batch of one step each."""
    x = obs
    for layer in params["encoder"]:
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
    x = jnp.concatenate([x, params["embed"][prev_action], prev_reward[..., None]], -1)
    h = gru_cell(params["gru"], h, x)
    return mlp(params["actor"], h), mlp(params["critic"], h)[..., 0], h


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
