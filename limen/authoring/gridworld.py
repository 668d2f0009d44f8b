"""Build an XLand-MiniGrid task: one call turns a goal, rules and tiles into a Task.

The step function calls xminigrid's own action, rule and goal code, but with the
task's goal and rules bound statically instead of dispatched through
``lax.switch`` over every goal and rule type, and without computing the built-in
observation (an evolved φ replaces it). The graph stays small, which is what
compile time depends on. ``tests/test_gridworld_env.py`` checks it against
``env.step`` step by step.
"""

from __future__ import annotations

import jax.numpy as jnp
import xminigrid
from xminigrid.core.actions import take_action
from xminigrid.core.constants import TILES_REGISTRY, Colors, Tiles
from xminigrid.core.rules import EmptyRule
from xminigrid.types import RuleSet

from limen.core.task import Budget, EnvStep, Task

from .gridworld_programs import DEFAULT_OBSERVATION, STATE_DOC, goal_reward
from .gridworld_raw import add_raw_hooks

TILE_IDS = {
    "EMPTY": 0, "FLOOR": 1, "WALL": 2, "BALL": 3, "SQUARE": 4, "PYRAMID": 5, "GOAL": 6,
    "KEY": 7, "DOOR_LOCKED": 8, "DOOR_CLOSED": 9, "DOOR_OPEN": 10, "HEX": 11, "STAR": 12,
}
COLOR_IDS = {
    "EMPTY": 0, "RED": 1, "GREEN": 2, "BLUE": 3, "PURPLE": 4, "YELLOW": 5, "GREY": 6,
    "BLACK": 7, "ORANGE": 8, "WHITE": 9, "BROWN": 10, "PINK": 11,
}
ACTIONS = ["FORWARD", "TURN_RIGHT", "TURN_LEFT", "PICKUP", "PUTDOWN", "TOGGLE"]
assert TILE_IDS["PYRAMID"] == Tiles.PYRAMID and COLOR_IDS["BLUE"] == Colors.BLUE


def tile(kind: str, color: str):
    return TILES_REGISTRY[TILE_IDS[kind], COLOR_IDS[color]]


# The reference's gridworld inner loop (Lossfunk/LIMEN configs/{easy_pickup,
# medium_place_near,hard_rule_chain}.yaml "training", limen/nn.py, limen/train.py,
# limen/train_utils.py, limen/adapters/xminigrid.py), for ``--ppo paper``.
PAPER_ENVS, PAPER_STEPS = 8192, 16
PAPER_PPO = {
    "network": "gru", "encoder_hidden": (256, 256), "gru_hidden": 512, "action_embed": 16,
    "head_hidden": 256, "reset_memory": False,  # its GRU runs on across episode ends
    "lr": 1e-3, "anneal_lr": True, "anneal_per_update": True, "adam_eps": 1e-8,
    "update_epochs": 1, "num_minibatches": 16, "gamma": 0.99, "gae_lambda": 0.95,
    "clip_eps": 0.2, "clip_value": True, "ent_coef": 0.01, "vf_coef": 0.5,
    "max_grad_norm": 0.5, "eval_sample": True, "success_rule": "before_limit",
}


def paper_budget(budget: Budget) -> dict:
    """8192 envs x 16 steps, 50 fitness episodes; the reference trains
    ``total_timesteps // num_steps // num_envs`` updates, so whole updates only, and
    evaluates after each (so one curve point per update)."""
    per_update = PAPER_ENVS * PAPER_STEPS
    updates = lambda steps: max(1, steps // per_update)  # noqa: E731
    return {"num_envs": PAPER_ENVS, "num_steps": PAPER_STEPS, "eval_episodes": 50,
            "full_steps": updates(budget.full_steps) * per_update,
            "cascade_steps": updates(budget.cascade_steps) * per_update,
            "chunks": updates(budget.full_steps)}


def xland_task(*, name, description, env_id, goal, rules, init_tiles, max_steps,
               budget: Budget, offline: dict, notes: str = "") -> Task:
    env, params = xminigrid.make(env_id)
    encoded = [r.encode() for r in rules] or [EmptyRule().encode()]
    ruleset = RuleSet(goal=goal.encode(), rules=jnp.stack(encoded),
                      init_tiles=jnp.stack(list(init_tiles)))
    params = params.replace(ruleset=ruleset, max_steps=max_steps)
    height, width = params.height, params.width

    def reset(key):
        return env.reset(params, key).state  # XLA drops the unused observation

    def step(key, state, action):
        del key  # gridworld dynamics are deterministic
        grid, agent, changed = take_action(state.grid, state.agent, action)
        for rule in rules:
            grid, agent = rule(grid, agent, action, changed)
        nxt = state.replace(grid=grid, agent=agent, step_num=state.step_num + 1)
        met = goal(grid, agent, action, changed)
        done = met | (nxt.step_num >= max_steps)
        return EnvStep(nxt, done, met, met.astype(jnp.float32)[None])

    def success(metric_sum, length, last):
        return metric_sum[0] > 0  # the goal was met before the step limit

    constants = {k: v for k, v in TILE_IDS.items() if k != "EMPTY"}
    constants.update({k: v for k, v in COLOR_IDS.items() if k != "EMPTY"})
    constants.update(EMPTY=0, H=height, W=width, MAX_STEPS=max_steps,
                     DIRECTIONS=jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]]))
    doc = STATE_DOC.format(H=height, W=width, MAX_STEPS=max_steps)
    task = Task(
        name=name,
        description=description + (("\n" + notes) if notes else ""),
        state_doc=doc,
        default_observation=DEFAULT_OBSERVATION,
        default_reward=goal_reward(goal),
        reset=reset,
        step=step,
        success=success,
        num_actions=env.num_actions(params),
        action_dim=None,
        max_steps=max_steps,
        budget=budget,
        constants=constants,
        # The gene library (limen/mutators/xland_genes.py) writes objects as ids: the
        # family's tables travel with the hints, so the core never imports this module.
        offline={**offline, "tile_ids": TILE_IDS, "color_ids": COLOR_IDS},
        family="xland",
        simulator=(env, params),
        presets={"paper": {"ppo": PAPER_PPO, "budget": paper_budget(budget)}},
        # Compile is most of a candidate's cost here: on an H100 these cut a fresh
        # worker's compile 17.6 -> 11.7 s at the same run time (results/README.md).
        xla_flags="--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false",
        # Candidates train in under a second and compile for ~11 s on the CPU beside the
        # GPU: several workers per GPU keep it busy. 8 on an H100 with 16 cores: 31
        # candidates in 101 s, against 130 s with 4 on an H200 (results/README.md).
        workers_per_device=8,
    )
    add_raw_hooks(task, height, width)
    return task


