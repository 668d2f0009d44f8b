# candidate c0005

# Written by LIMEN's offline mutator from the genome {"obs": ["linvel", "gyro", "gravity", "joint_pos", "joint_vel", "last_act", "pos_xy", "height", "heading", "push_force", "torque", "tilt", "drift_dist"], "reward": {"action_rate": 0.01, "drift_progress": 2.0, "success": 1.0, "tilt": 1.0}}
import jax
import jax.numpy as jnp


GAMMA = 0.97  # discount of potential terms


def body_xy(info):
    # the offset from the origin in the body's heading frame (forward, left)
    c, s = jnp.cos(info["heading"]), jnp.sin(info["heading"])
    x, y = info["pos_xy"][0], info["pos_xy"][1]
    return jnp.stack([c * x + s * y, -s * x + c * y])


def push_phase(info):
    # where the step is in the push cycle (a push starts at phase 0)
    angle = 2.0 * jnp.pi * (info["step_count"] % PUSH_INTERVAL) / PUSH_INTERVAL
    return jnp.stack([jnp.sin(angle), jnp.cos(angle)])


def potential_drift_progress(s):
    return -jnp.linalg.norm(s.info["pos_xy"]) / SUCCESS_DIST


def get_observation(state):
    parts = [
        jnp.ravel(state.info["local_linvel"]),  # linvel
        jnp.ravel(state.info["gyro"]),  # gyro
        jnp.ravel(state.info["gravity"]),  # gravity
        jnp.ravel(state.data.qpos[7:] - DEFAULT_POSE),  # joint_pos
        jnp.ravel(state.data.qvel[6:]),  # joint_vel
        jnp.ravel(state.info["last_act"]),  # last_act
        jnp.ravel(state.info["pos_xy"]),  # pos_xy
        jnp.ravel(state.info["height"]),  # height
        jnp.ravel(state.info["heading"]),  # heading
        jnp.ravel(state.info["push_force"] / 100.0),  # push_force
        jnp.ravel(state.data.actuator_force / 20.0),  # torque
        jnp.ravel(jnp.linalg.norm(state.info["gravity"][:2])),  # tilt
        jnp.ravel(jnp.linalg.norm(state.info["pos_xy"]) / SUCCESS_DIST),  # drift_dist
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 1.0 * (jnp.where((next_state.info["upvector"][2] >= 0.3) & (jnp.linalg.norm(next_state.info["pos_xy"]) < SUCCESS_DIST), 1.0, 0.0))  # success
    reward = reward + 1.0 * (-jnp.sum(jnp.square(next_state.info["gravity"][:2])))  # tilt
    reward = reward + 0.01 * (-jnp.sum(jnp.square(jnp.clip(action, -1.0, 1.0) - state.info["last_act"])))  # action_rate
    reward = reward + 2.0 * (GAMMA * potential_drift_progress(next_state) - potential_drift_progress(state))  # drift_progress
    return jnp.asarray(reward, jnp.float32)
