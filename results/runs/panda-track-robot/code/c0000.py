# candidate c0000

# ---- observation program ----
import jax.numpy as jnp


def get_observation(state):
    s = state.sensors
    return jnp.concatenate([s["joint_pos"], s["joint_vel"], s["gripper_pos"], s["target_pos"]])


# ---- reward program ----
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.where(next_state.info["gripper_target_dist"] < SUCCESS_DIST, 1.0, 0.0)
