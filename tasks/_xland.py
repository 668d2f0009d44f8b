"""Shared plumbing for XLand-MiniGrid tasks: one call turns a ruleset into a Task.

The step function calls xminigrid's own action, rule and goal code, but with the
task's goal and rules bound statically instead of dispatched through
``lax.switch`` over every goal and rule type, and without computing the built-in
observation (an evolved φ replaces it). The graph stays small, which is what
compile time depends on. ``tests/test_gridworld_env.py`` checks it against
``env.step`` step by step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import xminigrid
from xminigrid.core.actions import take_action
from xminigrid.core.constants import TILES_REGISTRY, Colors, Tiles
from xminigrid.core.goals import AgentHoldGoal, TileNearGoal
from xminigrid.core.rules import EmptyRule
from xminigrid.types import RuleSet

from limen.task import Budget, EnvStep, Task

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


STATE_DOC = """\
## The state your functions receive (xminigrid `State`, a JAX pytree)
| field | shape, dtype | meaning |
|---|---|---|
| `state.grid` | ({H}, {W}, 2) uint8 | `grid[y, x, 0]` tile id, `grid[y, x, 1]` colour id |
| `state.agent.position` | (2,) int32 | `[y, x]`, y grows downward, x rightward |
| `state.agent.direction` | () int32 | 0 up, 1 right, 2 down, 3 left |
| `state.agent.pocket` | (2,) uint8 | held `[tile, colour]`; `[0, 0]` when empty |
| `state.step_num` | () int32 | steps taken in this episode (limit {MAX_STEPS}) |

Tiles: EMPTY 0 (outside the map), FLOOR 1, WALL 2, BALL 3, SQUARE 4, PYRAMID 5, GOAL 6,
KEY 7, DOOR_LOCKED 8, DOOR_CLOSED 9, DOOR_OPEN 10, HEX 11, STAR 12. Pickable: 3, 4, 5, 7, 11, 12.
Colours: EMPTY 0, RED 1, GREEN 2, BLUE 3, PURPLE 4, YELLOW 5, GREY 6, BLACK 7 (floor),
ORANGE 8, WHITE 9, BROWN 10, PINK 11.
Actions (6, discrete): 0 FORWARD, 1 TURN_RIGHT, 2 TURN_LEFT, 3 PICKUP (the tile in front,
pocket must be empty), 4 PUTDOWN (onto the floor cell in front), 5 TOGGLE (open a door).
The tile in front: `state.agent.position + DIRECTIONS[state.agent.direction]` with
`DIRECTIONS = jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]])`.
Constants already defined for you (you may redefine them): the tile and colour names above
(colours as RED, GREEN, ...; BLACK for floor colour), DIRECTIONS, H = {H}, W = {W}, MAX_STEPS = {MAX_STEPS}.
Write `get_observation(state)` -> 1-D float32 array (at most 512 values) and
`compute_reward(state, action, next_state)` -> float32 scalar, with `jax` and `jax.numpy as jnp`
only: no Python `if`/`while` on array values (use `jnp.where`), no numpy, no I/O.
"""

# The paper's default observation: the 7x7 egocentric view the agent sees (tile and
# colour ids, scaled to [0, 1]), flattened. It says nothing about the pocket.
DEFAULT_OBSERVATION = '''\
import jax
import jax.numpy as jnp

VIEW = 7


def get_observation(state):
    grid = jnp.pad(state.grid, ((VIEW, VIEW), (VIEW, VIEW), (0, 0)))
    y = state.agent.position[0] + VIEW
    x = state.agent.position[1] + VIEW
    d = state.agent.direction
    # Top-left corner of the view for each facing; the agent stands at its bottom centre.
    corners = jnp.array([
        [y - VIEW + 1, x - VIEW // 2],
        [y - VIEW // 2, x],
        [y, x - VIEW // 2],
        [y - VIEW // 2, x - VIEW + 1],
    ])
    view = jax.lax.dynamic_slice(grid, (corners[d, 0], corners[d, 1], 0), (VIEW, VIEW, 2))
    view = jnp.stack([view, jnp.rot90(view, 1), jnp.rot90(view, 2), jnp.rot90(view, 3)])[d]
    return jnp.concatenate([
        view[:, :, 0].reshape(-1) / 12.0,
        view[:, :, 1].reshape(-1) / 11.0,
    ]).astype(jnp.float32)
'''

# The environment's own sparse reward, 1 - 0.9 t / T on the step the goal is met,
# written as an interface program so every mode evolves from the same kind of code.
_HOLD_REWARD = '''\
import jax.numpy as jnp

GOAL_TILE = ({tile}, {color})


def compute_reward(state, action, next_state):
    pocket = next_state.agent.pocket
    held = (pocket[0] == GOAL_TILE[0]) & (pocket[1] == GOAL_TILE[1])
    met = (action == 3) & held
    return jnp.where(met, 1.0 - 0.9 * next_state.step_num / MAX_STEPS, 0.0).astype(jnp.float32)
'''

_NEAR_REWARD = '''\
import jax.numpy as jnp

TILE_A = ({a_tile}, {a_color})
TILE_B = ({b_tile}, {b_color})
DIRECTIONS = jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]])


def _is(cell, ref):
    return (cell[..., 0] == ref[0]) & (cell[..., 1] == ref[1])


def compute_reward(state, action, next_state):
    # The goal is checked on PUTDOWN, at the cell in front of the agent.
    grid = next_state.grid
    front = next_state.agent.position + DIRECTIONS[next_state.agent.direction]
    cell = grid[front[0], front[1]]
    around = grid[front[0] + DIRECTIONS[:, 0], front[1] + DIRECTIONS[:, 1]]
    met = (_is(cell, TILE_A) & jnp.any(_is(around, TILE_B))) | (
        _is(cell, TILE_B) & jnp.any(_is(around, TILE_A)))
    met = met & (action == 4)
    return jnp.where(met, 1.0 - 0.9 * next_state.step_num / MAX_STEPS, 0.0).astype(jnp.float32)
'''


def _goal_reward(goal) -> str:
    if isinstance(goal, AgentHoldGoal):
        t = [int(v) for v in goal.tile]
        return _HOLD_REWARD.format(tile=t[0], color=t[1])
    if isinstance(goal, TileNearGoal):
        a, b = [int(v) for v in goal.tile_a], [int(v) for v in goal.tile_b]
        return _NEAR_REWARD.format(a_tile=a[0], a_color=a[1], b_tile=b[0], b_color=b[1])
    raise NotImplementedError(f"no default reward for {type(goal).__name__}")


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
        default_reward=_goal_reward(goal),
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
    _add_raw_hooks(task, height, width)
    return task


def raw_fields(height: int, width: int) -> dict:
    """The raw state a robot-side φ receives, field -> (shape, dtype) (see ``limen.robot.bags``)."""
    return {"grid": ((height, width, 2), "uint8"), "position": ((2,), "int32"),
            "direction": ((), "int32"), "pocket": ((2,), "uint8"), "step_num": ((), "int32")}


def raw_from_state(state) -> dict:
    """The raw fields of a (possibly batched) State, as NumPy arrays."""
    import numpy as np
    return {"grid": np.asarray(state.grid), "position": np.asarray(state.agent.position),
            "direction": np.asarray(state.agent.direction),
            "pocket": np.asarray(state.agent.pocket), "step_num": np.asarray(state.step_num)}


def _add_raw_hooks(task: Task, height: int, width: int) -> None:
    """The ROS bridge's hooks: rebuild a State from raw fields, and decide success from
    a recorded trajectory by re-checking the goal with the task's own step."""
    template = task.reset(jax.random.key(0))  # key, goal and rule encodings, carry

    def state_from_raw(raw: dict):
        agent = template.agent.replace(
            position=jnp.asarray(raw["position"], jnp.int32).reshape(2),
            direction=jnp.asarray(raw["direction"], jnp.int32).reshape(()),
            pocket=jnp.asarray(raw["pocket"], jnp.uint8).reshape(2))
        return template.replace(grid=jnp.asarray(raw["grid"], jnp.uint8).reshape(height, width, 2),
                                agent=agent,
                                step_num=jnp.asarray(raw["step_num"], jnp.int32).reshape(()))

    @jax.jit
    def _met(grid, position, direction, pocket, step_num, action):
        def one(g, p, d, k, n, a):
            state = state_from_raw({"grid": g, "position": p, "direction": d, "pocket": k,
                                    "step_num": n})
            return task.step(None, state, a).terminated
        return jax.vmap(one)(grid, position, direction, pocket, step_num, action)

    def success_from_raw(raw: dict) -> bool:
        """raw: (T+1, ...) arrays of the fields above (the states acted in, then the
        final one; T rows also work) plus ``action`` (T,), the action taken in each.
        Success: the goal is met by some step's action."""
        n = len(raw["action"])
        fields = [jnp.asarray(raw[k])[:n] for k in ("grid", "position", "direction", "pocket",
                                                      "step_num")]
        return bool(jnp.any(_met(*fields, jnp.asarray(raw["action"]).astype(jnp.int32))))

    task.raw_fields = raw_fields(height, width)
    task.state_from_raw = state_from_raw
    task.success_from_raw = success_from_raw
    task.raw_from_state = raw_from_state
