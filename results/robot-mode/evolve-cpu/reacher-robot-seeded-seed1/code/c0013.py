# candidate c0013

# Written by LIMEN's offline mutator from the genome {"obs": ["joint_pos", "joint_vel", "target_pos", "finger_pos", "to_target", "direction", "joint_sincos", "finger_vel"], "reward": {"success": 0.125, "wide": 0.5}}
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
        jnp.ravel(state.sensors["joint_pos"]),  # joint_pos
        jnp.ravel(state.sensors["joint_vel"]),  # joint_vel
        jnp.ravel(state.sensors["target_pos"]),  # target_pos
        jnp.ravel(state.sensors["finger_pos"]),  # finger_pos
        jnp.ravel((state.sensors["target_pos"] - state.sensors["finger_pos"]) / 0.1),  # to_target
        jnp.ravel((state.sensors["target_pos"] - state.sensors["finger_pos"]) / jnp.maximum(jnp.linalg.norm((state.sensors["target_pos"] - state.sensors["finger_pos"])), 1e-3)),  # direction
        jnp.ravel(jnp.concatenate([jnp.sin(state.sensors["joint_pos"]), jnp.cos(state.sensors["joint_pos"])])),  # joint_sincos
        jnp.ravel(state.sensors["finger_vel"]),  # finger_vel
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 0.125 * (jnp.where(next_state.info["dist"] < SUCCESS_RADIUS, 1.0, 0.0))  # success
    reward = reward + 0.5 * (jnp.exp(-jnp.square(next_state.info["dist"]) / 0.1 ** 2))  # wide
    return jnp.asarray(reward, jnp.float32)
