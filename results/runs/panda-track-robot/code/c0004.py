# candidate c0004

# Written by LIMEN's offline mutator from the genome {"obs": ["joint_pos", "joint_vel", "gripper_pos", "target_pos", "dist"], "reward": {"success": 16.0}}
import jax
import jax.numpy as jnp


GAMMA = 0.97  # discount of potential terms


JOINT_LO = jnp.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])  # arm joint limits (rad), from the model
JOINT_HI = jnp.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def target_at(info, ahead):
    # the target `ahead` seconds from now, from the trajectory's parameters
    p, t = info["traj_params"], info["time"] + ahead
    return jnp.stack([
        TARGET_CENTER[0] + TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_x"] * t + p["phase_x"]),
        TARGET_CENTER[1] + TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_y"] * t + p["phase_y"]),
        TARGET_CENTER[2] + 0.7 * TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_z"] * t)])


def phase(info):
    p, t = info["traj_params"], info["time"]
    angles = TARGET_SPEED * jnp.stack([p["freq_x"], p["freq_y"], p["freq_z"]]) * t
    angles = angles + jnp.stack([p["phase_x"], p["phase_y"], 0.0])
    return jnp.concatenate([jnp.sin(angles), jnp.cos(angles)])


def get_observation(state):
    parts = [
        jnp.ravel(state.sensors["joint_pos"]),  # joint_pos
        jnp.ravel(state.sensors["joint_vel"]),  # joint_vel
        jnp.ravel(state.sensors["gripper_pos"]),  # gripper_pos
        jnp.ravel(state.sensors["target_pos"]),  # target_pos
        jnp.ravel(jnp.linalg.norm(state.sensors["target_pos"] - state.sensors["gripper_pos"]) / 0.05),  # dist
    ]
    return jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])


def compute_reward(state, action, next_state):
    reward = jnp.float32(0.0)
    reward = reward + 16.0 * (jnp.where(next_state.info["gripper_target_dist"] < SUCCESS_DIST, 1.0, 0.0))  # success
    return jnp.asarray(reward, jnp.float32)
