"""The two action distributions: categorical (discrete actions, from logits) and a
diagonal Gaussian with a state-independent log std (continuous actions)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

LOG_2PI = math.log(2 * math.pi)


def categorical_sample(key, logits):
    """An action per row of ``logits``, and its log-probability."""
    action = jax.random.categorical(key, logits)
    return action, categorical_logp_entropy(logits, action)[0]


def categorical_logp_entropy(logits, action):
    """Log-probabilities of ``action`` and the mean entropy over the batch."""
    logp_all = jax.nn.log_softmax(logits)
    logp = jnp.take_along_axis(logp_all, action[..., None], -1)[..., 0]
    return logp, -(jnp.exp(logp_all) * logp_all).sum(-1).mean()


def gaussian_logp(mu, log_std, a):
    z = (a - mu) * jnp.exp(-log_std)
    return -0.5 * jnp.sum(z ** 2 + 2 * log_std + LOG_2PI, axis=-1)


def gaussian_entropy(log_std):
    return jnp.sum(log_std + 0.5 * (LOG_2PI + 1.0))
