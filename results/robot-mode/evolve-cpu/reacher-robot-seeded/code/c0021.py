# candidate c0021

# Written by LIMEN's offline mutator from the genome {"obs": ["joint_pos", "target_pos", "last_act", "to_target", "joint_sincos"], "reward": {"action": 0.05, "approach": 50.0, "near": 1.0, "settle": 0.5, "success": 4.0}}
import jax
import jax.numpy as jnp


GAMMA = 0.99  # discount of potential terms


def target_polar(info):
    # the target's distance from the shoulder (/0.1 m) and its bearing (sin, cos)
    x, y = info["target_pos"][0], info["target_pos"][1]
    r = jnp.sqrt(x * x + y * y)
    return jnp.stack([r / 0.1, y / jnp.maximum(r, 1e-6), x / jnp.maximum(r, 1e-6)])


def potential_approach(s):
    return -s.info["dist"]


def get_observation(state):
    parts = [
        jnp.ravel(state.sensors["joint_pos"]),  # joint_pos
        jnp.ravel(state.sensors["target_pos"]),  # target_pos
        jnp.ravel(state.sensors["last_act"]),  # last_act
        jnp.ravel((state.sensors["target_pos"] - state.sensors["finger_pos"]) / 0.1),  # to_target
        jnp.ravel(jnp.concatenate([jnp.sin(state.sensors["joint_pos"]), jnp.cos(state.sensors["joint_pos"])])),  # joint_sincos
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 4.0 * (jnp.where(next_state.info["dist"] < SUCCESS_RADIUS, 1.0, 0.0))  # success
    reward = reward + 1.0 * (jnp.exp(-jnp.square(next_state.info["dist"]) / (2.0 * SUCCESS_RADIUS) ** 2))  # near
    reward = reward + 50.0 * (GAMMA * potential_approach(next_state) - potential_approach(state))  # approach
    reward = reward + 0.5 * (-jnp.exp(-jnp.square(next_state.info["dist"]) / (2.0 * SUCCESS_RADIUS) ** 2) * jnp.sum(jnp.square(next_state.info["finger_vel"])))  # settle
    reward = reward + 0.05 * (-jnp.sum(jnp.square(jnp.clip(action, -1.0, 1.0))))  # action
    return jnp.asarray(reward, jnp.float32)
