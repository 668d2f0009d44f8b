import jax.numpy as jnp


def get_observation(state):
    info = state.info
    return jnp.concatenate([
        info["local_linvel"],
        info["gyro"],
        info["gravity"],
        state.data.qpos[7:] - DEFAULT_POSE,
        state.data.qvel[6:],
        info["last_act"],
        info["pos_xy"],
        jnp.reshape(info["height"], (1,)),
        jnp.reshape(info["heading"], (1,)),  # error from the start heading, 0
        info["push_force"] / 100.0,
    ])


import jax.numpy as jnp


def compute_reward(state, action, next_state):
    upright = next_state.info["upvector"][2] >= 0.3
    near = jnp.linalg.norm(next_state.info["pos_xy"]) < SUCCESS_DIST
    return jnp.where(upright & near, 1.0, 0.0)
