# interface the policy was trained with (task gridworld-easy)

import jax.numpy as jnp

# Task constants this interface uses (from the task file)
MAX_STEPS = 80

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

GOAL_TILE = (5, 3)


def compute_reward(state, action, next_state):
    pocket = next_state.agent.pocket
    held = (pocket[0] == GOAL_TILE[0]) & (pocket[1] == GOAL_TILE[1])
    met = (action == 3) & held
    return jnp.where(met, 1.0 - 0.9 * next_state.step_num / MAX_STEPS, 0.0).astype(jnp.float32)
