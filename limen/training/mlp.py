"""The MLP actor-critic: separate actor and critic MLPs on φ, and for continuous actions
a Gaussian with a state-independent log std, its samples clipped to [-1, 1] for the
environment; with the running observation statistics that normalise φ.

Parameters are plain dicts of arrays (``{"actor": [{"w", "b"}, ...], "critic": ...}``),
the form ``limen.training.policy`` saves and runs with NumPy alone.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from limen.training.distributions import (categorical_logp_entropy, categorical_sample,
                                          gaussian_entropy, gaussian_logp)

ACTIVATIONS = {"tanh": jnp.tanh, "swish": jax.nn.swish, "relu": jax.nn.relu}


def dense_init(key, n_in, n_out, scale):
    """An orthogonal-initialised layer with zero bias (both networks' layers)."""
    w = jax.nn.initializers.orthogonal(scale)(key, (n_in, n_out), jnp.float32)
    return {"w": w, "b": jnp.zeros((n_out,), jnp.float32)}


def init_mlp(key, sizes, last_scale):
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = last_scale if i == len(sizes) - 2 else math.sqrt(2.0)
        layers.append(dense_init(keys[i], a, b, scale))
    return layers


def mlp(layers, x, act=jnp.tanh):
    for layer in layers[:-1]:
        x = act(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def init_policy(key, obs_dim, num_actions, hidden, critic_hidden=None, log_std=None,
                critic_dim=None):
    """Actor and critic MLPs; ``log_std`` (a float) adds a Gaussian's log std parameter.
    ``critic_dim``: the critic's input size where it reads more than φ (robot mode)."""
    ka, kc = jax.random.split(key)
    params = {"actor": init_mlp(ka, (obs_dim, *hidden, num_actions), 0.01),
              "critic": init_mlp(kc, (critic_dim or obs_dim, *(critic_hidden or hidden), 1),
                                 1.0)}
    if log_std is not None:
        params["log_std"] = jnp.full((num_actions,), log_std, jnp.float32)
    return params


def policy_apply(params, obs, act=jnp.tanh, critic_obs=None):
    """The actor's output (logits, or the Gaussian's mean) and the critic's value (of
    ``critic_obs`` where the critic reads more than the actor)."""
    critic_in = obs if critic_obs is None else critic_obs
    return mlp(params["actor"], obs, act), mlp(params["critic"], critic_in, act)[..., 0]


def sample_action(params, out, key, continuous: bool):
    """An action and its log-probability (continuous: the unclipped Gaussian sample)."""
    if continuous:
        a = out + jnp.exp(params["log_std"]) * jax.random.normal(key, out.shape)
        return a, gaussian_logp(out, params["log_std"], a)
    return categorical_sample(key, out)


def logp_entropy(params, out, action, continuous: bool):
    """Log-probabilities of ``action`` under the policy output ``out``, and its entropy."""
    if continuous:
        # Entropy first: the order of the uses sets the order log_std's gradient sums
        # them in, and so its last bits.
        entropy = gaussian_entropy(params["log_std"])
        return gaussian_logp(out, params["log_std"], action), entropy
    return categorical_logp_entropy(out, action)


def env_action(action, continuous: bool):
    """What the environment is given: continuous actions clipped to its [-1, 1] range."""
    return jnp.clip(action, -1.0, 1.0) if continuous else action


def init_obs_stats(obs_dim):
    """Running (mean, var, count) of observations; count starts near 0."""
    return (jnp.zeros((obs_dim,), jnp.float32), jnp.ones((obs_dim,), jnp.float32),
            jnp.array(1e-4, jnp.float32))


def update_obs_stats(stats, batch):
    """Merge a (N, D) batch into running statistics (parallel Welford)."""
    mean, var, count = stats
    n = batch.shape[0]
    b_mean, b_var = batch.mean(0), batch.var(0)
    total = count + n
    delta = b_mean - mean
    m2 = var * count + b_var * n + delta ** 2 * count * n / total
    return mean + delta * n / total, m2 / total, total


def normalize_obs(stats, obs):
    mean, var, _ = stats
    return jnp.clip((obs - mean) / jnp.sqrt(var + 1e-8), -10.0, 10.0)
