# candidate c0006

# Written by LIMEN's offline mutator from the genome {"obs": ["body_vel", "gyro", "gravity", "joint_offset", "joint_vel", "last_act", "odom_xy", "heading", "torque_scaled", "tilt", "drift_dist", "heading_sincos"], "reward": {"action_rate": 0.02, "drift_progress": 2.0, "success": 1.0, "tilt": 1.0}}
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
        jnp.ravel(state.sensors["body_vel"]),  # body_vel
        jnp.ravel(state.sensors["gyro"]),  # gyro
        jnp.ravel(state.sensors["gravity"]),  # gravity
        jnp.ravel(state.sensors["joint_pos"] - DEFAULT_POSE),  # joint_offset
        jnp.ravel(state.sensors["joint_vel"]),  # joint_vel
        jnp.ravel(state.sensors["last_act"]),  # last_act
        jnp.ravel(state.sensors["odom_xy"]),  # odom_xy
        jnp.ravel(state.sensors["heading"]),  # heading
        jnp.ravel(state.sensors["joint_torque"] / 20.0),  # torque_scaled
        jnp.ravel(jnp.linalg.norm(state.sensors["gravity"][:2])),  # tilt
        jnp.ravel(jnp.linalg.norm(state.sensors["odom_xy"]) / SUCCESS_DIST),  # drift_dist
        jnp.ravel(jnp.stack([jnp.sin(state.sensors["heading"]), jnp.cos(state.sensors["heading"])])),  # heading_sincos
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 1.0 * (jnp.where((next_state.info["upvector"][2] >= 0.3) & (jnp.linalg.norm(next_state.info["pos_xy"]) < SUCCESS_DIST), 1.0, 0.0))  # success
    reward = reward + 1.0 * (-jnp.sum(jnp.square(next_state.info["gravity"][:2])))  # tilt
    reward = reward + 0.02 * (-jnp.sum(jnp.square(jnp.clip(action, -1.0, 1.0) - state.info["last_act"])))  # action_rate
    reward = reward + 2.0 * (GAMMA * potential_drift_progress(next_state) - potential_drift_progress(state))  # drift_progress
    return jnp.asarray(reward, jnp.float32)
