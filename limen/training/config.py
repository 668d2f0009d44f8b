"""The trainer's settings: ``PPOConfig``, a task's own settings and its named presets.

Settings travel as a flat dict of ``PPOConfig`` field names (a task's ``ppo``, a
preset's ``ppo``, a run's ``run.json``, a sandboxed worker's job): ``config_for`` turns
one into a ``PPOConfig``, ``preset_overrides`` gives a preset's as that dict.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from limen.core.task import Task

NETWORKS, SUCCESS_RULES = ("mlp", "gru"), ("task", "before_limit", "step_fraction")


@dataclass(frozen=True)
class PPOConfig:
    """Every hyperparameter of both trainers, in one place, grouped by who reads them.

    Flat rather than nested: every stored form of these settings is a flat dict of
    these names, and old ``run.json`` files must keep loading.
    """

    # PPO itself, whatever the network.
    lr: float = 2e-3
    anneal_lr: bool = True  # linear decay to 0 over the whole run
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    update_epochs: int = 2
    num_minibatches: int = 16
    adam_eps: float = 1e-5
    clip_value: bool = True  # clipped value loss (off: plain squared error, as Brax)
    # Eval success: task (the task's rule), before_limit (the episode ended before the step
    # limit) or step_fraction (mean over the max_steps of task.step_success, Brax-style;
    # MLP only).
    success_rule: str = "task"
    # How the seeds share one compiled graph: "vmap" (in parallel), "map" (one after
    # another, lax.map) or "auto": vmap on accelerators, map on CPU, where XLA:CPU
    # wedges its thread pool on a vmapped scan of gradient steps (seen with jax 0.10.2).
    seed_batching: str = "auto"
    preset: str = ""  # a label: which trainer preset (``--ppo NAME``) these settings came from
    network: str = "mlp"  # mlp (limen.training.mlp_trainer) or gru (limen.training.gru_trainer)

    # The MLP trainer (network "mlp"); the GRU trainer uses none of these (it refuses
    # normalize_obs and more than one rollout per update).
    hidden: tuple = (256, 256)  # actor MLP (and critic unless critic_hidden is given)
    critic_hidden: tuple | None = None
    activation: str = "tanh"  # tanh, swish or relu
    normalize_obs: bool | None = None  # running mean/var of φ; None: on for continuous actions
    init_log_std: float = -0.5  # Gaussian policies: initial log std of every action
    # With anneal_lr, hold the rate constant within one update (the GRU trainer always does).
    anneal_per_update: bool = False
    rollouts_per_update: int = 1  # rollouts gathered per update (Brax: batch x minibatches / envs)
    # Sample eval actions; None: discrete yes, continuous the mean (the GRU always samples).
    eval_sample: bool | None = None

    # The GRU trainer (network "gru", the reference's recurrent actor-critic).
    encoder_hidden: tuple = (256, 256)  # ReLU MLP before the GRU
    gru_hidden: int = 512
    action_embed: int = 16  # size of the previous action's embedding
    head_hidden: int = 256  # one tanh layer in the actor and in the critic
    reset_memory: bool = True  # zero the memory when an episode starts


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


def trainer_preset(task_name: str, name: str | None) -> tuple[dict, dict]:
    """``--ppo NAME`` (the ROS node's ``ppo`` parameter) as (PPO, budget) overrides: none
    for no name or ``ours`` (LIMEN's trainer), else the task's preset of that name
    (ValueError if it has none)."""
    if not name or name == "ours":
        return {}, {}
    from limen.core.task import load_task
    return preset_overrides(load_task(task_name), name)


def check_config(task: Task, cfg: PPOConfig) -> None:
    """Refuse settings neither trainer can run, naming the field and its choices (the GRU
    trainer refuses more: ``gru_trainer.refuse_unsupported``)."""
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
