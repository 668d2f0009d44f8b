"""The gridworld tasks' texts: the state doc and the default φ and R programs.

The defaults are the paper's: φ is the agent's 7x7 egocentric view, R the environment's
own sparse reward written as an interface program, so every mode evolves from the same
kind of code.
"""

from xminigrid.core.goals import AgentHoldGoal, TileNearGoal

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


def goal_reward(goal) -> str:
    if isinstance(goal, AgentHoldGoal):
        t = [int(v) for v in goal.tile]
        return _HOLD_REWARD.format(tile=t[0], color=t[1])
    if isinstance(goal, TileNearGoal):
        a, b = [int(v) for v in goal.tile_a], [int(v) for v in goal.tile_b]
        return _NEAR_REWARD.format(a_tile=a[0], a_color=a[1], b_tile=b[0], b_color=b[1])
    raise NotImplementedError(f"no default reward for {type(goal).__name__}")

