# candidate c0019

# Written by LIMEN's offline mutator from the genome {"obs": ["joint_pos", "joint_vel", "target_pos", "finger_vel"], "reward": {"success": 0.25}}
import jax
import jax.numpy as jnp


GAMMA = 0.99  # discount of potential terms


def target_polar(info):
    # the target's distance from the shoulder (/0.1 m) and its bearing (sin, cos)
    x, y = info["target_pos"][0], info["target_pos"][1]
    r = jnp.sqrt(x * x + y * y)
    return jnp.stack([r / 0.1, y / jnp.maximum(r, 1e-6), x / jnp.maximum(r, 1e-6)])


def get_observation(state):
    parts = [
        jnp.ravel(state.data.qpos),  # joint_pos
        jnp.ravel(state.data.qvel),  # joint_vel
        jnp.ravel(state.info["target_pos"]),  # target_pos
        jnp.ravel(state.info["finger_vel"]),  # finger_vel
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 0.25 * (jnp.where(next_state.info["dist"] < SUCCESS_RADIUS, 1.0, 0.0))  # success
    return jnp.asarray(reward, jnp.float32)
