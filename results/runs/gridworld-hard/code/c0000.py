# candidate c0000

# ---- observation program ----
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


# ---- reward program ----
import jax.numpy as jnp

TILE_A = (3, 2)
TILE_B = (11, 5)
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
