# candidate c0000

# ---- observation program ----
import jax.numpy as jnp


def get_observation(state):
    return jnp.concatenate([
        state.data.qpos[:7],
        state.data.qvel[:7],
        state.info["gripper_pos"],
        state.info["target_pos"],
    ])


# ---- reward program ----
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.where(next_state.info["gripper_target_dist"] < SUCCESS_DIST, 1.0, 0.0)
