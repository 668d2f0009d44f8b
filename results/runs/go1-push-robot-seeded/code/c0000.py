# candidate c0000

# ---- observation program ----
import jax.numpy as jnp


def get_observation(state):
    s = state.sensors
    return jnp.concatenate([
        s["body_vel"],
        s["gyro"],
        s["gravity"],
        s["joint_pos"] - DEFAULT_POSE,
        s["joint_vel"],
        s["last_act"],
        s["odom_xy"],
        jnp.reshape(s["heading"], (1,)),
    ])


# ---- reward program ----
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    upright = next_state.info["upvector"][2] >= 0.3
    near = jnp.linalg.norm(next_state.info["pos_xy"]) < SUCCESS_DIST
    return jnp.where(upright & near, 1.0, 0.0)
