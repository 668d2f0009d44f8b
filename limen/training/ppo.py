"""The fixed inner loop: PPO in the PureJaxRL style, discrete or continuous actions.

``make_trainer`` returns two jitted functions over a batch of seeds (``jax.vmap`` on
accelerators):
``init(keys)`` and ``advance(runner)``. ``advance`` runs one chunk of PPO updates
(env step + φ + R + update, one graph) and then measures the task's success metric
on fresh evaluation episodes. The same compiled ``advance`` serves every chunk, so
a candidate compiles once whatever its budget: the cascade is the first chunks of
the full run, not a second training.

Continuous actions (MuJoCo tasks): a Gaussian policy with a state-independent log
std, actions clipped to [-1, 1] for the environment, running observation
normalisation (statistics updated after each update's epochs, so a rollout and its
loss see the same ones), and the critic's value of the final state added to the
reward where an episode is cut by its time limit rather than ended.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from limen.task import Budget, Task


@dataclass(frozen=True)
class PPOConfig:
    """Every hyperparameter of the trainer, in one place."""

    lr: float = 2e-3
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    update_epochs: int = 2
    num_minibatches: int = 16
    hidden: tuple = (256, 256)  # actor MLP (and critic unless critic_hidden is given)
    critic_hidden: tuple | None = None
    activation: str = "tanh"  # tanh, swish or relu
    normalize_obs: bool | None = None  # running mean/var of φ; None: on for continuous actions
    init_log_std: float = -0.5  # Gaussian policies: initial log std of every action
    # How the seeds share one compiled graph: "vmap" (in parallel), "map" (one after
    # another, lax.map) or "auto": vmap on accelerators, map on CPU, where XLA:CPU
    # wedges its thread pool on a vmapped scan of gradient steps (seen with jax 0.10.2).
    seed_batching: str = "auto"
    # Fields a trainer preset (``--ppo paper``) sets; the defaults are this trainer's own.
    preset: str = ""  # a label: which preset these settings came from
    network: str = "mlp"  # mlp, or gru (limen.training.recurrent: the reference's recurrent net)
    encoder_hidden: tuple = (256, 256)  # gru: ReLU MLP before the GRU
    gru_hidden: int = 512
    action_embed: int = 16  # gru: size of the previous action's embedding
    head_hidden: int = 256  # gru: one tanh layer in the actor and in the critic
    reset_memory: bool = True  # gru: zero the memory when an episode starts
    adam_eps: float = 1e-5
    anneal_per_update: bool = False  # linear decay held constant within one update
    clip_value: bool = True  # clipped value loss (off: plain squared error, as Brax)
    rollouts_per_update: int = 1  # rollouts gathered per update (Brax: batch x minibatches / envs)
    eval_sample: bool | None = None  # sample eval actions; None: discrete yes, continuous mean
    # Eval success: task (the task's rule), before_limit (the episode ended before the step
    # limit) or step_fraction (mean over the max_steps of task.step_success, Brax-style).
    success_rule: str = "task"


def config_for(task: Task, **overrides) -> PPOConfig:
    """The task's own PPO settings (``task.ppo``) with ``overrides`` on top."""
    merged = {**getattr(task, "ppo", {}), **overrides}
    unknown = sorted(set(merged) - {f.name for f in fields(PPOConfig)})
    if unknown:
        raise ValueError(f"unknown PPO setting(s) {', '.join(unknown)}")
    return PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in merged.items()})


def preset_overrides(task: Task, name: str) -> tuple[dict, dict]:
    """A named trainer preset of ``task`` (``--ppo NAME``) as (PPO, budget) overrides,
    JSON-ready, to store in a run's settings like any other override."""
    presets = getattr(task, "presets", None) or {}
    if name not in presets:
        known = ", ".join(sorted(presets)) or "none"
        raise ValueError(f"task {task.name} has no trainer preset {name!r} (its presets: {known})")
    p = presets[name]
    ppo = {k: list(v) if isinstance(v, tuple) else v for k, v in p.get("ppo", {}).items()}
    return {"preset": name, **ppo}, dict(p.get("budget", {}))


def _dense_init(key, n_in, n_out, scale):
    w = jax.nn.initializers.orthogonal(scale)(key, (n_in, n_out), jnp.float32)
    return {"w": w, "b": jnp.zeros((n_out,), jnp.float32)}


def init_mlp(key, sizes, last_scale):
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        scale = last_scale if i == len(sizes) - 2 else math.sqrt(2.0)
        layers.append(_dense_init(keys[i], a, b, scale))
    return layers


ACTIVATIONS = {"tanh": jnp.tanh, "swish": jax.nn.swish, "relu": jax.nn.relu}


def mlp(layers, x, act=jnp.tanh):
    for layer in layers[:-1]:
        x = act(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


def init_policy(key, obs_dim, num_actions, hidden, critic_hidden=None, log_std=None):
    """Actor and critic MLPs; ``log_std`` (a float) adds a Gaussian's log std parameter."""
    ka, kc = jax.random.split(key)
    params = {"actor": init_mlp(ka, (obs_dim, *hidden, num_actions), 0.01),
              "critic": init_mlp(kc, (obs_dim, *(critic_hidden or hidden), 1), 1.0)}
    if log_std is not None:
        params["log_std"] = jnp.full((num_actions,), log_std, jnp.float32)
    return params


def policy_apply(params, obs, act=jnp.tanh):
    return mlp(params["actor"], obs, act), mlp(params["critic"], obs, act)[..., 0]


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


LOG_2PI = math.log(2 * math.pi)


def gaussian_logp(mu, log_std, a):
    z = (a - mu) * jnp.exp(-log_std)
    return -0.5 * jnp.sum(z ** 2 + 2 * log_std + LOG_2PI, axis=-1)


class Runner(NamedTuple):
    params: Any
    opt_state: Any
    env_state: Any
    obs: jax.Array
    key: jax.Array
    ep_return: jax.Array
    ep_metric: jax.Array
    ep_len: jax.Array
    obs_stats: Any = None  # (mean, var, count) of φ, used when observations are normalised


class Trainer(NamedTuple):
    init: Any  # keys (S, 2) -> Runner batched over seeds
    advance: Any  # Runner -> (Runner, metrics per seed): train then evaluate, one graph
    chunks: int
    cascade_chunks: int
    steps_per_chunk: int
    train: Any = None  # Runner -> (Runner, training metrics): the chunk's updates alone
    evaluate: Any = None  # Runner -> (next key, eval metrics): fresh episodes alone


def _seed_map(mode: str):
    if mode == "auto":
        mode = "map" if jax.default_backend() == "cpu" else "vmap"
    if mode == "vmap":
        return jax.vmap
    if mode == "map":
        return lambda fn: (lambda xs: jax.lax.map(fn, xs))
    raise ValueError(f"seed_batching must be auto, vmap or map, not {mode!r}")


def episode_step(runner, r, out, v_success, obs_bad, r_bad):
    """One step's episode bookkeeping, shared by both trainers: the running return, metric
    and length (zeroed where an episode ended), ``done`` as floats, and the step's stats
    (episodes ended, won, their return; non-finite φ and R fractions)."""
    ep_return = runner.ep_return + r
    ep_metric = runner.ep_metric + out.metric
    ep_len = runner.ep_len + 1
    won = v_success(ep_metric, ep_len, out.metric)
    done = out.done.astype(jnp.float32)
    stats = jnp.stack([jnp.sum(done), jnp.sum(done * won), jnp.sum(done * ep_return),
                       jnp.mean(obs_bad), jnp.mean(r_bad)])
    keep = 1.0 - done
    return (ep_return * keep, ep_metric * keep[:, None], ep_len * keep), done, stats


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


def error_of(task: Task):
    """The batched episode error the eval sums (zeros where the task defines none)."""
    if task.episode_error is None:
        return lambda metric, length: jnp.zeros_like(length)
    v_error = jax.vmap(task.episode_error)
    return lambda metric, length: v_error(metric, jnp.maximum(length, 1.0))


def eval_metrics(task: Task, success, length, error) -> dict:
    out = {"eval_success": success, "eval_length": length}
    if task.episode_error is not None:
        out["eval_error"] = error
    return out


def assemble(task: Task, cfg, init_one, update, updates_per_chunk: int, evaluate,
             chunks: int, cascade_chunks: int, steps_per_chunk: int) -> Trainer:
    """Both trainers' last step: one seed's ``init``, chunk of ``update`` scans and
    ``evaluate(runner, key) -> (success, length, error)``, jitted and mapped over seeds."""
    def train_one(runner):
        runner, m = jax.lax.scan(update, runner, None, updates_per_chunk)
        episodes = m[:, 0].sum()
        return runner, {
            "train_success": m[:, 1].sum() / jnp.maximum(episodes, 1.0),
            "train_return": m[:, 2].sum() / jnp.maximum(episodes, 1.0),
            "train_episodes": episodes,
            "nonfinite_obs": m[:, 3].mean(),
            "nonfinite_reward": m[:, 4].mean(),
            "value_loss": m[:, 5].mean(),
            "entropy": m[:, 6].mean(),
        }

    def eval_one(runner):
        """The runner's next key and the eval metrics (reads the runner, does not donate it)."""
        key, k_eval = jax.random.split(runner.key)
        return key, eval_metrics(task, *evaluate(runner, k_eval))

    def advance_one(runner):
        runner, m = train_one(runner)
        key, e = eval_one(runner)
        return runner._replace(key=key), {**e, **m}

    over_seeds = _seed_map(cfg.seed_batching)
    return Trainer(jax.jit(over_seeds(init_one)),
                   jax.jit(over_seeds(advance_one), donate_argnums=0),
                   chunks, cascade_chunks, steps_per_chunk,
                   jax.jit(over_seeds(train_one), donate_argnums=0),
                   jax.jit(over_seeds(eval_one)))


def _tree_where(cond, a, b):
    def pick(x, y):
        c = jnp.reshape(cond, cond.shape + (1,) * (x.ndim - cond.ndim))
        return jnp.where(c, x, y)
    return jax.tree.map(pick, a, b)


def _finite(x):
    ok = jnp.isfinite(x)
    return jnp.where(ok, x, 0.0), ~ok


def plan(budget: Budget, rollouts: int = 1):
    """Chunks, updates per chunk and the cascade's chunk count for a budget."""
    per_update = budget.num_envs * budget.num_steps * rollouts
    total_updates = max(1, round(budget.full_steps / per_update))
    chunks = max(1, min(budget.chunks, total_updates))
    updates_per_chunk = math.ceil(total_updates / chunks)
    cascade = round(budget.cascade_steps / (updates_per_chunk * per_update))
    return chunks, updates_per_chunk, min(max(cascade, 1), chunks)


def prefix_checkpoint(shorter: Budget, longer: Budget, cfg: PPOConfig) -> int | None:
    """The checkpoint (chunks done) at which a ``longer`` training on the same seeds has
    done exactly the whole ``shorter`` one, or None. It needs a learning rate that does not
    anneal (the schedule spans the whole run) and chunks of the same size: then one 2x
    re-training also gives the 1x result on its seeds (``limen eval --longer 2``)."""
    same = ("num_envs", "num_steps", "seeds", "eval_episodes")
    if cfg.anneal_lr or any(getattr(shorter, k) != getattr(longer, k) for k in same):
        return None
    k = cfg.rollouts_per_update
    (c1, u1, _), (c2, u2, _) = plan(shorter, k), plan(longer, k)
    return c1 if u1 == u2 and c1 <= c2 else None


NETWORKS, SUCCESS_RULES = ("mlp", "gru"), ("task", "before_limit", "step_fraction")


def _check_config(task: Task, cfg: PPOConfig) -> None:
    """Refuse settings the trainer cannot run, naming the field and its choices."""
    if cfg.network not in NETWORKS:
        raise ValueError(f"PPOConfig.network must be one of {', '.join(NETWORKS)}, "
                         f"not {cfg.network!r}")
    if cfg.success_rule not in SUCCESS_RULES:
        raise ValueError(f"PPOConfig.success_rule must be one of {', '.join(SUCCESS_RULES)}, "
                         f"not {cfg.success_rule!r}")
    if cfg.success_rule == "step_fraction" and getattr(task, "step_success", None) is None:
        raise ValueError(f"success_rule 'step_fraction' needs task.step_success, which "
                         f"{task.name} does not define")
    if cfg.rollouts_per_update < 1:
        raise ValueError("PPOConfig.rollouts_per_update must be at least 1")


def make_trainer(task: Task, observe, reward, obs_dim: int, budget: Budget,
                 cfg: PPOConfig = PPOConfig()) -> Trainer:
    _check_config(task, cfg)
    if cfg.network == "gru":
        from limen.training.recurrent import make_recurrent_trainer
        return make_recurrent_trainer(task, observe, reward, obs_dim, budget, cfg)
    continuous = not task.discrete
    E, T, K = budget.num_envs, budget.num_steps, cfg.rollouts_per_update
    chunks, updates_per_chunk, cascade_chunks = plan(budget, K)
    total_updates = chunks * updates_per_chunk
    batch = E * T * K
    minibatch = batch // cfg.num_minibatches
    n_act = task.action_dim if continuous else task.num_actions
    act = ACTIVATIONS[cfg.activation]
    norm_on = continuous if cfg.normalize_obs is None else cfg.normalize_obs
    v_reset, v_step = jax.vmap(task.reset), jax.vmap(task.step)
    v_obs, v_rew = jax.vmap(observe), jax.vmap(reward)
    v_success = jax.vmap(task.success)
    episode_error = error_of(task)

    sched = (optax.linear_schedule(cfg.lr, 0.0, total_updates * cfg.update_epochs
                                   * cfg.num_minibatches) if cfg.anneal_lr else cfg.lr)
    if cfg.anneal_lr and cfg.anneal_per_update:
        per_update = cfg.update_epochs * cfg.num_minibatches
        sched = lambda count: cfg.lr * (1.0 - (count // per_update) / total_updates)  # noqa: E731
    tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                     optax.adam(sched, eps=cfg.adam_eps))

    def observe_safe(states):
        obs, bad = _finite(v_obs(states))
        return obs, jnp.any(bad, axis=-1)

    def forward(params, stats, obs):
        """Policy output (logits or Gaussian mean) and value of raw observations."""
        return policy_apply(params, normalize_obs(stats, obs) if norm_on else obs, act)

    def sample(params, out, key):
        """An action and its log-probability (continuous: unclipped Gaussian sample)."""
        if continuous:
            a = out + jnp.exp(params["log_std"]) * jax.random.normal(key, out.shape)
            return a, gaussian_logp(out, params["log_std"], a)
        a = jax.random.categorical(key, out)
        return a, jnp.take_along_axis(jax.nn.log_softmax(out), a[:, None], -1)[:, 0]

    def log_prob_entropy(params, out, action):
        if continuous:
            ent = jnp.sum(params["log_std"] + 0.5 * (LOG_2PI + 1.0))
            return gaussian_logp(out, params["log_std"], action), ent
        logp_all = jax.nn.log_softmax(out)
        logp = jnp.take_along_axis(logp_all, action[:, None], -1)[:, 0]
        return logp, -(jnp.exp(logp_all) * logp_all).sum(-1).mean()

    def env_action(a):
        return jnp.clip(a, -1.0, 1.0) if continuous else a

    def init_one(key):
        k_net, k_env, key = jax.random.split(key, 3)
        params = init_policy(k_net, obs_dim, n_act, cfg.hidden, cfg.critic_hidden,
                             cfg.init_log_std if continuous else None)
        env_state = v_reset(jax.random.split(k_env, E))
        obs, _ = observe_safe(env_state)
        zeros = jnp.zeros((E,), jnp.float32)
        return Runner(params, tx.init(params), env_state, obs, key, zeros,
                      jnp.zeros((E, task.metric_size), jnp.float32), zeros,
                      init_obs_stats(obs_dim))

    def env_step(runner: Runner, _):
        key, k_act, k_step, k_reset = jax.random.split(runner.key, 4)
        out_pi, value = forward(runner.params, runner.obs_stats, runner.obs)
        action, logp = sample(runner.params, out_pi, k_act)
        applied = env_action(action)
        out = v_step(jax.random.split(k_step, E), runner.env_state, applied)
        r, r_bad = _finite(v_rew(runner.env_state, applied, out.state))
        r_train = r
        if continuous:  # a time-limit cut is not an end: bootstrap from the final state
            final_obs, _ = observe_safe(out.state)
            _, final_v = forward(runner.params, runner.obs_stats, final_obs)
            cut = out.done & ~out.terminated
            r_train = r + cfg.gamma * jax.lax.stop_gradient(final_v) * cut
        next_state = _tree_where(out.done, v_reset(jax.random.split(k_reset, E)), out.state)
        next_obs, obs_bad = observe_safe(next_state)

        (ep_return, ep_metric, ep_len), done, stats = episode_step(
            runner, r, out, v_success, obs_bad, r_bad)
        runner = Runner(runner.params, runner.opt_state, next_state, next_obs, key,
                        ep_return, ep_metric, ep_len, runner.obs_stats)
        return runner, (action, logp, value, r_train, done, stats)

    def rollout(runner: Runner):
        def body(carry, _):
            obs = carry.obs  # the observation the action was chosen on
            carry, transition = env_step(carry, None)
            return carry, (obs, *transition)
        return jax.lax.scan(body, runner, None, T)

    def loss_fn(params, stats, obs, action, old_logp, old_value, adv, target):
        out_pi, value = forward(params, stats, obs)
        logp, entropy = log_prob_entropy(params, out_pi, action)
        v_clip = old_value + jnp.clip(value - old_value, -cfg.clip_eps, cfg.clip_eps)
        if cfg.clip_value:
            v_loss = 0.5 * jnp.maximum((value - target) ** 2, (v_clip - target) ** 2).mean()
        else:
            v_loss = 0.5 * ((value - target) ** 2).mean()
        ratio = jnp.exp(logp - old_logp)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv)
        total = pg.mean() + cfg.vf_coef * v_loss - cfg.ent_coef * entropy
        return total, (v_loss, entropy)

    def segment(runner: Runner, _):
        """One rollout and its advantages (bootstrapped from the state it ends in)."""
        runner, (obs, action, logp, value, r, done, stats) = rollout(runner)
        _, last_value = forward(runner.params, runner.obs_stats, runner.obs)
        adv, target = gae(value, r, done, last_value, cfg.gamma, cfg.gae_lambda)
        return runner, (obs, action, logp, value, adv, target, stats)

    def update(runner: Runner, _):
        if K == 1:
            runner, (obs, action, logp, value, adv, target, stats) = segment(runner, None)
        else:  # K rollouts in a row, each with its own advantages, trained on as one batch
            runner, (obs, action, logp, value, adv, target, stats) = jax.lax.scan(
                segment, runner, None, K)
            stats = stats.reshape((K * T,) + stats.shape[2:])
        lead = 2 if K == 1 else 3  # (T, E) or (K, T, E) leading axes
        data = jax.tree.map(lambda x: x.reshape((batch,) + x.shape[lead:]),
                            (obs, action, logp, value, adv, target))

        def epoch(carry, _):
            params, opt_state, key = carry
            key, k_perm = jax.random.split(key)
            perm = jax.random.permutation(k_perm, batch)
            mbs = jax.tree.map(lambda x: x[perm].reshape((cfg.num_minibatches, minibatch)
                                                         + x.shape[1:]), data)

            def step(carry, mb):
                params, opt_state = carry
                (_, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(
                    params, runner.obs_stats, *mb)
                upd, opt_state = tx.update(grads, opt_state, params)
                return (optax.apply_updates(params, upd), opt_state), aux
            (params, opt_state), aux = jax.lax.scan(step, (params, opt_state), mbs)
            return (params, opt_state, key), aux

        key, k_epochs = jax.random.split(runner.key)
        (params, opt_state, _), (v_loss, entropy) = jax.lax.scan(
            epoch, (runner.params, runner.opt_state, k_epochs), None, cfg.update_epochs)
        runner = runner._replace(params=params, opt_state=opt_state, key=key)
        if norm_on:  # after the epochs: the next rollout and its loss share statistics
            runner = runner._replace(obs_stats=update_obs_stats(
                runner.obs_stats, obs.reshape((batch, obs_dim))))
        s = stats.sum(0)
        return runner, jnp.concatenate([s[:3], stats[:, 3:].mean(0),
                                        jnp.stack([v_loss.mean(), entropy.mean()])])

    sample_eval = (not continuous) if cfg.eval_sample is None else cfg.eval_sample
    v_step_success = (jax.vmap(task.step_success) if cfg.success_rule == "step_fraction"
                      else None)

    def success_gain(metric, length, last, ended, live):
        """What one eval step adds to an episode's success (see PPOConfig.success_rule)."""
        if cfg.success_rule == "before_limit":
            return ended * (length < task.max_steps)
        if cfg.success_rule == "step_fraction":
            return live * v_step_success(metric, length, last) / task.max_steps
        return ended * v_success(metric, length, last)

    def evaluate(params, obs_stats, key):
        """Fresh episodes with the current policy (continuous: its mean action); the
        task's success decides each."""
        n = budget.eval_episodes
        k_reset, key = jax.random.split(key)
        state = v_reset(jax.random.split(k_reset, n))
        obs, _ = observe_safe(state)
        zeros = jnp.zeros((n,), jnp.float32)
        init = (state, obs, key, jnp.zeros((n, task.metric_size)), zeros, zeros, zeros, zeros,
                zeros)

        def body(carry, _):
            state, obs, key, metric, length, over, won, ep_len, err = carry
            key, k_act, k_step = jax.random.split(key, 3)
            out_pi, _ = forward(params, obs_stats, obs)
            action = env_action(sample(params, out_pi, k_act)[0] if sample_eval else out_pi)
            out = v_step(jax.random.split(k_step, n), state, action)
            live = 1.0 - over
            metric = metric + out.metric * live[:, None]
            length = length + live
            ended = out.done.astype(jnp.float32) * live
            won = won + success_gain(metric, length, out.metric, ended, live)
            ep_len = ep_len + ended * length
            err = err + ended * episode_error(metric, length)
            obs, _ = observe_safe(out.state)
            return (out.state, obs, key, metric, length, jnp.maximum(over, ended), won,
                    ep_len, err), None
        (_, _, _, metric, length, over, won, ep_len, err), _ = jax.lax.scan(
            body, init, None, task.max_steps)
        ep_len = ep_len + (1.0 - over) * length
        err = err + (1.0 - over) * episode_error(metric, length)
        return jnp.mean(won), jnp.mean(ep_len), jnp.mean(err)

    return assemble(task, cfg, init_one, update, updates_per_chunk,
                    lambda runner, key: evaluate(runner.params, runner.obs_stats, key),
                    chunks, cascade_chunks, updates_per_chunk * batch)


def compile_threads() -> int:
    """Graphs compiled at once: ``LIMEN_COMPILE_THREADS``, else 3 where cores are spare (the
    GPU machine's 16) and 1 on small CPUs, where the threads only contend."""
    return max(1, int(os.environ.get("LIMEN_COMPILE_THREADS")
                      or (3 if (os.cpu_count() or 1) >= 6 else 1)))


def compile_trainer(trainer: Trainer, keys):
    """Compile ahead of time, so compile and run seconds are measured apart.

    ``init``, one chunk of training and the evaluation are three graphs compiled at once
    in threads (XLA compiles off the GIL): a candidate waits for the largest, not the sum.
    Returns ``(init, advance, runner, seconds)``; ``advance(runner)`` runs the compiled
    chunk then the evaluation, as ``trainer.advance`` does in one graph.
    """
    from concurrent.futures import ThreadPoolExecutor

    t0 = time.perf_counter()
    if trainer.train is None or trainer.evaluate is None:  # a trainer with one graph only
        init = trainer.init.lower(keys).compile()
        runner = init(keys)
        return init, trainer.advance.lower(runner).compile(), runner, time.perf_counter() - t0
    shapes = jax.eval_shape(trainer.init, keys)
    lowered = [trainer.init.lower(keys), trainer.train.lower(shapes),
               trainer.evaluate.lower(shapes)]
    with ThreadPoolExecutor(compile_threads()) as pool:
        init, train, evaluate = pool.map(lambda low: low.compile(), lowered)
    runner = init(keys)

    def advance(runner):
        runner, m = train(runner)
        key, e = evaluate(runner)
        return runner._replace(key=key), {**e, **m}

    return init, advance, runner, time.perf_counter() - t0
