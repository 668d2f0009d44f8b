import jax.numpy as jnp

GAMMA = 0.99


def get_observation(state):
    i = state.info
    return jnp.concatenate([
        jnp.sin(state.data.qpos), jnp.cos(state.data.qpos),
        state.data.qvel,
        i["to_target"] / 0.1,
        i["finger_vel"],
        jnp.reshape(i["dist"] / SUCCESS_RADIUS, (1,)),
    ])


def compute_reward(state, action, next_state):
    d = next_state.info["dist"]
    near = jnp.exp(-jnp.square(d) / (2.0 * SUCCESS_RADIUS) ** 2)
    approach = 20.0 * (GAMMA * -next_state.info["dist"] + state.info["dist"])
    settle = -0.5 * near * jnp.sum(jnp.square(next_state.info["finger_vel"]))
    return jnp.where(d < SUCCESS_RADIUS, 1.0, 0.0) + near + approach + settle
