# Interface discovered by LIMEN for task go1-push
# candidate c0000 (iteration 0), success 0.307 (per seed: 0.172, 0.109, 0.641)
# observation dimension 48, reward AST nodes 56
# Score it again: limen eval --task go1-push --interface THIS_FILE

import jax.numpy as jnp

# Task constants this interface uses (from the task file)
DEFAULT_POSE = jnp.array([0.10000000149011612, 0.8999999761581421, -1.7999999523162842, -0.10000000149011612, 0.8999999761581421, -1.7999999523162842, 0.10000000149011612, 0.8999999761581421, -1.7999999523162842, -0.10000000149011612, 0.8999999761581421, -1.7999999523162842])
SUCCESS_DIST = 0.1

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
