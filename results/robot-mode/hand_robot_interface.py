import jax.numpy as jnp

GAMMA = 0.99


def get_observation(state):
    # results/mujoco-cpu/hand_interface.py's φ, read from the arm's sensors only
    s = state.sensors
    to_target = s["target_pos"] - s["finger_pos"]
    return jnp.concatenate([
        jnp.sin(s["joint_pos"]), jnp.cos(s["joint_pos"]),
        s["joint_vel"],
        to_target / 0.1,
        s["finger_vel"],
        jnp.reshape(jnp.linalg.norm(to_target) / SUCCESS_RADIUS, (1,)),
    ])


def compute_reward(state, action, next_state):
    d = next_state.info["dist"]
    near = jnp.exp(-jnp.square(d) / (2.0 * SUCCESS_RADIUS) ** 2)
    approach = 20.0 * (GAMMA * -next_state.info["dist"] + state.info["dist"])
    settle = -0.5 * near * jnp.sum(jnp.square(next_state.info["finger_vel"]))
    return jnp.where(d < SUCCESS_RADIUS, 1.0, 0.0) + near + approach + settle
