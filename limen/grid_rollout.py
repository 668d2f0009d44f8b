"""Train one policy on an interface and roll out one episode, for JAX (gridworld) tasks.

The MuJoCo tasks have a native rollout (``limen.rollout``); this is the gridworld
counterpart. It runs inside the sandboxed worker (it executes candidate code), and
returns plain NumPy: per-step raw fields (the state *before* each action), the
observation, the action (the policy's argmax, as :class:`MlpPolicy` acts robot-side),
the reward and success, plus the trained actor weights.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def train_actor(task, interface, budget, cfg, seed: int = 0):
    """PPO on the interface with one seed, at the given budget; returns (checked, actor)."""
    import jax

    from limen.evaluate import check
    from limen.ppo import compile_trainer, make_trainer

    checked = check(task, interface)
    budget = budget._replace(seeds=1)
    trainer = make_trainer(task, checked.get_observation, checked.compute_reward,
                           checked.obs_dim, budget, cfg)
    keys = jax.random.split(jax.random.key(seed), 1)
    _, advance, runner, _ = compile_trainer(trainer, keys)
    for _ in range(trainer.chunks):
        runner, _ = advance(runner)
    actor = jax.tree.map(lambda x: np.asarray(x[0]), runner.params["actor"])
    return checked, actor


def rollout(task, checked, actor, seed: int = 0) -> dict:
    """One episode (until done or the step limit) with the argmax policy."""
    import jax
    import jax.numpy as jnp

    from limen.ppo import mlp

    actor_j = jax.tree.map(jnp.asarray, actor)

    @jax.jit
    def run(key):
        def body(carry, _):
            state, over = carry
            obs = checked.get_observation(state)
            action = jnp.argmax(mlp(actor_j, obs))
            out = task.step(None, state, action)
            r = checked.compute_reward(state, action, out.state)
            return (out.state, over | out.done), (state, obs, action, r, out.terminated, over)
        _, ys = jax.lax.scan(body, (task.reset(key), jnp.asarray(False)), None, task.max_steps)
        return ys

    states, obs, action, reward, met, over = run(jax.random.key(seed))
    live = ~np.asarray(over)  # steps before the episode ended
    steps = int(live.sum())
    raw = {k: v[:steps] for k, v in task.raw_from_state(states).items()}
    return {"raw": raw, "obs": np.asarray(obs[:steps], np.float32),
            "action": np.asarray(action[:steps]), "reward": np.asarray(reward[:steps], np.float32),
            "success": bool(np.asarray(met)[:steps].any())}


def rollout_job(task: str, observation: str, reward: str, budget: dict, ppo: dict, seed: int,
                progress=None) -> dict:
    """What the sandboxed worker runs for a rollout request (see ``limen_ros`` sim)."""
    from limen.ppo import PPOConfig
    from limen.program import Interface
    from limen.task import load_task

    t = load_task(task)
    if not hasattr(t, "raw_from_state"):
        raise NotImplementedError(f"task {task} has no JAX rollout hooks; use limen.rollout")
    cfg = PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ppo.items()})
    say = progress or (lambda **kw: None)
    say(stage="train")
    checked, actor = train_actor(t, Interface(observation, reward), t.budget._replace(**budget),
                                 cfg, seed)
    say(stage="rollout")
    out = rollout(t, checked, actor, seed)
    out["actor"] = actor
    return out


class MlpPolicy:
    """The trained actor in NumPy: ``act(obs)`` is the argmax action."""

    def __init__(self, layers):
        self.layers = layers

    def act(self, obs):
        x = np.asarray(obs, np.float32)
        for layer in self.layers[:-1]:
            x = np.tanh(x @ layer["w"] + layer["b"])
        return int(np.argmax(x @ self.layers[-1]["w"] + self.layers[-1]["b"]))


def save_actor(path, actor) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{f"{i}_{k}": v for i, layer in enumerate(actor) for k, v in layer.items()})
    return path


def load_actor(path) -> MlpPolicy:
    data = np.load(path)
    n = len({k.split("_")[0] for k in data.files})
    return MlpPolicy([{"w": data[f"{i}_w"], "b": data[f"{i}_b"]} for i in range(n)])
