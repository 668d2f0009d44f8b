"""panda-track: the Panda's gripper follows a randomised 3-D Lissajous target.

Numbers from the paper's reference implementation (PandaTracking):
control dt 0.02 s over 4 physics steps of 0.005 s; action = change of the joint
position targets x 0.04 rad per step, clipped to the actuator ranges; 500 control
steps (10 s). The target at time t = step_count x 0.02 s is
    x = 0.45 + 0.10 sin(0.35 fx t + px),  y = 0.10 sin(0.35 fy t + py),
    z = 0.18 + 0.07 sin(0.35 fz t),
with fx, fy ~ U[1, 3], fz ~ U[0.8, 2], px, py ~ U[0, 2 pi] drawn at reset.
The episode ends early only if the simulation produces NaN. Success: mean gripper-
to-target distance over the 500 steps < 2 cm.
"""

import math

import jax

from limen.authoring import mujoco as mj
from limen.core.task import Budget

TASK_NAME = "panda-track"
CTRL_DT, SIM_DT = 0.02, 0.005
ACTION_SCALE = 0.04
MAX_STEPS = 500
TARGET_SPEED, TARGET_RADIUS = 0.35, 0.10
TARGET_CENTER = (0.45, 0.0, 0.18)
Z_AMPLITUDE = 0.7  # vertical radius, as a fraction of TARGET_RADIUS
FREQ_XY, FREQ_Z, PHASE = (1.0, 3.0), (0.8, 2.0), (0.0, 2 * math.pi)
SUCCESS_DIST = 0.02
TRAJ_KEYS = ("freq_x", "freq_y", "freq_z", "phase_x", "phase_y")

RAW_FIELDS = {  # name -> shape of state.info's entries in a raw record (after state.data's)
    "target_pos": (3,), "target_vel": (3,), "gripper_pos": (3,), "gripper_target_dist": (),
    "step_count": (), "time": (), "prev_ctrl": (8,),
    "traj_params": (5,),  # freq_x, freq_y, freq_z, phase_x, phase_y (a dict in state.info)
    "cumulative_tracking_error": (), "tracking_steps": (),
}
NESTED = {"traj_params": TRAJ_KEYS}

STATE_DOC = mj.doc_head("Franka Emika Panda", info="values") + """\
| `state.data.qpos` | (16,) | 7 arm joint angles, 2 finger positions, 7 cube pose (unused) |
| `state.data.qvel` | (15,) | 7 arm joint velocities, 2 finger, 6 cube (unused) |
| `state.data.ctrl` | (8,) | joint position targets (7 arm + gripper) |
| `state.data.actuator_force` | (8,) | actuator forces |
| `state.info["target_pos"]` | (3,) | the target now (m) |
| `state.info["target_vel"]` | (3,) | its velocity (m/s, analytic) |
| `state.info["gripper_pos"]` | (3,) | the gripper site (m) |
| `state.info["gripper_target_dist"]` | () | distance between them (m) |
| `state.info["step_count"]` | () float | control steps taken (episode: 500) |
| `state.info["time"]` | () | step_count * CTRL_DT (s) |
| `state.info["prev_ctrl"]` | (8,) | control targets before the last action |
| `state.info["traj_params"]` | dict | `freq_x`, `freq_y`, `freq_z`, `phase_x`, `phase_y` (scalars) |
| `state.info["cumulative_tracking_error"]` | () | sum of distances so far |
| `state.info["tracking_steps"]` | () | steps summed |
Target: x = TARGET_CENTER[0] + 0.10 sin(0.35 freq_x t + phase_x), y = 0.10 sin(0.35 freq_y t
+ phase_y), z = TARGET_CENTER[2] + 0.07 sin(0.35 freq_z t). Actions: 8 values in [-1, 1]
(clipped): ctrl = clip(ctrl + 0.04 * action, limits); the 8th drives the fingers.
Constants defined for you: CTRL_DT = 0.02, ACTION_SCALE = 0.04, MAX_STEPS = 500,
TARGET_SPEED = 0.35, TARGET_RADIUS = 0.1, TARGET_CENTER (3,), SUCCESS_DIST = 0.02.
Success: mean gripper-target distance over the episode < 0.02 m.
"""

DEFAULT_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    return jnp.concatenate([
        state.data.qpos[:7],
        state.data.qvel[:7],
        state.info["gripper_pos"],
        state.info["target_pos"],
    ])
'''

# Sparse success: 1 on each step the gripper is within 2 cm of the target.
DEFAULT_REWARD = '''\
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.where(next_state.info["gripper_target_dist"] < SUCCESS_DIST, 1.0, 0.0)
'''

# Hints for the offline mutator (limen/mutators/mujoco_genes.py): features φ may concatenate
# (name -> size, expression) and reward terms R may sum (name -> weight, expression or
# potential); the first four features are the default φ. The gripper's velocity is not in
# one state, so it is only a reward term, by finite difference over the transition.
_I, _N = 'state.info', 'next_state.info'
_D = f'{_N}["gripper_target_dist"]'
_ACT = 'jnp.clip(action, -1.0, 1.0)'
_HELPERS = '''\
JOINT_LO = jnp.array({lo})  # arm joint limits (rad), from the model
JOINT_HI = jnp.array({hi})


def target_at(info, ahead):
    # the target `ahead` seconds from now, from the trajectory's parameters
    p, t = info["traj_params"], info["time"] + ahead
    return jnp.stack([
        TARGET_CENTER[0] + TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_x"] * t + p["phase_x"]),
        TARGET_CENTER[1] + TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_y"] * t + p["phase_y"]),
        TARGET_CENTER[2] + {z_amp} * TARGET_RADIUS * jnp.sin(TARGET_SPEED * p["freq_z"] * t)])


def phase(info):
    p, t = info["traj_params"], info["time"]
    angles = TARGET_SPEED * jnp.stack([p["freq_x"], p["freq_y"], p["freq_z"]]) * t
    angles = angles + jnp.stack([p["phase_x"], p["phase_y"], 0.0])
    return jnp.concatenate([jnp.sin(angles), jnp.cos(angles)])
'''


def offline_hints(joint_lo, joint_hi) -> dict:
    helpers = _HELPERS.format(lo=[round(float(x), 4) for x in joint_lo],
                              hi=[round(float(x), 4) for x in joint_hi], z_amp=Z_AMPLITUDE)
    kernel = lambda sigma: f'jnp.exp(-jnp.square({_D}) / {sigma} ** 2)'  # noqa: E731
    margin = 'jnp.minimum(next_state.data.qpos[:7] - JOINT_LO, JOINT_HI - next_state.data.qpos[:7])'
    return {
        "features": {
            "joint_pos": (7, 'state.data.qpos[:7]'),
            "joint_vel": (7, 'state.data.qvel[:7]'),
            "gripper_pos": (3, f'{_I}["gripper_pos"]'),
            "target_pos": (3, f'{_I}["target_pos"]'),
            "error": (3, f'({_I}["target_pos"] - {_I}["gripper_pos"]) / 0.05'),
            "dist": (1, f'{_I}["gripper_target_dist"] / 0.05'),
            "target_vel": (3, f'{_I}["target_vel"] / 0.1'),
            "lead_error": (3, f'(target_at(state.info, 0.1) - {_I}["gripper_pos"]) / 0.05'),
            "fingers": (2, 'state.data.qpos[7:9] * 25.0'),
            "ctrl": (8, 'state.data.ctrl'),
            "prev_ctrl": (8, f'{_I}["prev_ctrl"]'),
            "last_action": (8, f'(state.data.ctrl - {_I}["prev_ctrl"]) / ACTION_SCALE'),
            "ctrl_error": (7, 'state.data.ctrl[:7] - state.data.qpos[:7]'),
            "joint_margin": (7, 'jnp.minimum(state.data.qpos[:7] - JOINT_LO, '
                                'JOINT_HI - state.data.qpos[:7])'),
            "time": (1, f'{_I}["time"] / (MAX_STEPS * CTRL_DT)'),
            "phase": (6, 'phase(state.info)'),
            "traj_params": (5, f'jnp.stack([{_I}["traj_params"]["freq_x"] / 3.0, '
                               f'{_I}["traj_params"]["freq_y"] / 3.0, '
                               f'{_I}["traj_params"]["freq_z"] / 2.0, '
                               f'{_I}["traj_params"]["phase_x"] / (2 * jnp.pi), '
                               f'{_I}["traj_params"]["phase_y"] / (2 * jnp.pi)])'),
        },
        "terms": {
            "success": (1.0, f'jnp.where({_D} < SUCCESS_DIST, 1.0, 0.0)'),
            "inside_1cm": (1.0, f'jnp.where({_D} < 0.01, 1.0, 0.0)'),
            "neg_dist": (10.0, f'-{_D}'),
            "kernel_1cm": (1.0, kernel(0.01)),
            "kernel_2cm": (1.0, kernel(0.02)),
            "kernel_5cm": (1.0, kernel(0.05)),
            "kernel_10cm": (0.5, kernel(0.1)),
            "approach": (10.0, {"potential": '-s.info["gripper_target_dist"]'}),
            "vel_match": (1.0, f'-jnp.sum(jnp.square(({_N}["gripper_pos"] - {_I}["gripper_pos"]) '
                               f'/ CTRL_DT - {_N}["target_vel"]))'),
            "action_rate": (0.01, f'-jnp.sum(jnp.square({_ACT} - (state.data.ctrl - '
                                  f'{_I}["prev_ctrl"]) / ACTION_SCALE))'),
            "action": (0.01, f'-jnp.sum(jnp.square({_ACT}))'),
            "joint_margin": (0.1, f'-jnp.sum(jnp.maximum(0.1 - {margin}, 0.0))'),
            "joint_vel": (1e-3, '-jnp.sum(jnp.square(next_state.data.qvel[:7]))'),
        },
        "default": {"obs": ["joint_pos", "joint_vel", "gripper_pos", "target_pos"],
                    "reward": {"success": 1.0}},
        "helpers": helpers,
        "robot_features": ROBOT_FEATURES,
        "robot_default": ["joint_pos", "joint_vel", "gripper_pos", "target_pos"],
        "robot_port": ROBOT_PORT,
    }


# The robot's sensors (robot mode, --observe robot: φ reads only these, as state.sensors).
# MuJoCo Playground's Panda tasks add no observation noise, and we found no published
# noise figure for the Panda's joint readings: the stds below are our choice (small, as
# its absolute encoders are). The commanded target, its velocity, the trajectory clock
# and the joint targets are the controller's own values: exact. The gripper position is
# forward kinematics of the measured joints: the true position plus the error the
# encoders' noise gives it at the arm's reach (~0.8 m x 5e-4 rad).
SENSORS = {
    "joint_pos": mj.Sensor((7,), lambda s, xp: s.data.qpos[:7], noise=5e-4,
                           doc="arm joint encoders (rad)"),
    "joint_vel": mj.Sensor((7,), lambda s, xp: s.data.qvel[:7], noise=5e-3,
                           doc="arm joint velocities (rad/s)"),
    "fingers": mj.Sensor((2,), lambda s, xp: s.data.qpos[7:9], noise=1e-4,
                         doc="finger positions (m)"),
    "ctrl": mj.Sensor((8,), lambda s, xp: s.data.ctrl,
                      doc="the joint position targets now commanded (7 arm + gripper)"),
    "target_pos": mj.Sensor((3,), lambda s, xp: s.info["target_pos"],
                            doc="the commanded target (m)"),
    "target_vel": mj.Sensor((3,), lambda s, xp: s.info["target_vel"],
                            doc="its velocity (m/s)"),
    "time": mj.Sensor((), lambda s, xp: s.info["time"], doc="the trajectory clock (s)"),
    "gripper_pos": mj.Sensor((3,), lambda s, xp: s.info["gripper_pos"], noise=4e-4,
                             doc="the gripper, by forward kinematics of the joints (m)"),
}

# How a Panda's drivers publish those sensors (robot mode's standard ROS messages,
# limen/rosio/sensor_msgs.py): message -> (ROS type, {message field: sensor}).
SENSOR_MESSAGES = {
    "joint_states": ("sensor_msgs/JointState", {"position": "joint_pos", "velocity": "joint_vel"}),
    "gripper_states": ("sensor_msgs/JointState", {"position": "fingers"}),
    "joint_commands": ("sensor_msgs/JointState", {"position": "ctrl"}),
    "target": ("geometry_msgs/PointStamped", {"point": "target_pos", "clock": "time"}),
    "target_velocity": ("geometry_msgs/Vector3Stamped", {"vector": "target_vel"}),
    "gripper": ("geometry_msgs/PointStamped", {"point": "gripper_pos"}),
}

ROBOT_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    s = state.sensors
    return jnp.concatenate([s["joint_pos"], s["joint_vel"], s["gripper_pos"], s["target_pos"]])
'''

_S = 'state.sensors'
ROBOT_FEATURES = {  # besides each sensor as it reads (limen/core/mode.py)
    "error": (3, f'({_S}["target_pos"] - {_S}["gripper_pos"]) / 0.05'),
    "dist": (1, f'jnp.linalg.norm({_S}["target_pos"] - {_S}["gripper_pos"]) / 0.05'),
    "target_vel_scaled": (3, f'{_S}["target_vel"] / 0.1'),
    "lead_error": (3, f'({_S}["target_pos"] + 0.1 * {_S}["target_vel"] - {_S}["gripper_pos"]) '
                      '/ 0.05'),
    "fingers_scaled": (2, f'{_S}["fingers"] * 25.0'),
    "ctrl_error": (7, f'{_S}["ctrl"][:7] - {_S}["joint_pos"]'),
    "clock": (1, f'{_S}["time"] / (MAX_STEPS * CTRL_DT)'),
}

# How each sim-mode feature reads on the robot (--seed-from a sim-mode run,
# limen/mutators/port.py). None: no sensor measures it (the previous command and the
# action derived from it, the joint limits' margin, the trajectory's own parameters).
ROBOT_PORT = {
    "joint_pos": "joint_pos", "joint_vel": "joint_vel", "gripper_pos": "gripper_pos",
    "target_pos": "target_pos", "error": "error", "dist": "dist",
    "target_vel": "target_vel_scaled", "lead_error": "lead_error", "fingers": "fingers_scaled",
    "ctrl": "ctrl", "prev_ctrl": None, "last_action": None, "ctrl_error": "ctrl_error",
    "joint_margin": None, "time": "clock", "phase": None, "traj_params": None,
}


def load_model():
    """Playground's scene of the menagerie Panda and a cube that this task leaves alone (so
    qpos is 16 long, as in the paper); MJX runs it with ``impl="jax"``."""
    return mj.playground_model("manipulation/franka_emika_panda/xmls", "mjx_single_cube.xml",
                               "franka_emika_panda")


def target(t, p, xp):
    """Target position and velocity at time t for trajectory parameters p (a dict)."""
    w = TARGET_SPEED
    cx, cy, cz = TARGET_CENTER
    r, rz = TARGET_RADIUS, Z_AMPLITUDE * TARGET_RADIUS
    ax, ay, az = (w * p["freq_x"] * t + p["phase_x"], w * p["freq_y"] * t + p["phase_y"],
                  w * p["freq_z"] * t)
    pos = xp.stack([cx + r * xp.sin(ax), cy + r * xp.sin(ay), cz + rz * xp.sin(az)])
    vel = xp.stack([r * w * p["freq_x"] * xp.cos(ax), r * w * p["freq_y"] * xp.cos(ay),
                    rz * w * p["freq_z"] * xp.cos(az)])
    return pos, vel


class Panda(mj.Hooks):
    """Joint targets moved by the actions; the mocap target moved along its trajectory."""

    def __init__(self, model):
        super().__init__(model)
        self.gripper = model.site("gripper").id
        self.mocap = int(model.body("mocap_target").mocapid[0])
        self.lo, self.hi = model.actuator_ctrlrange.T.copy()

    def dynamics(self, key, m):
        # Robot mode's randomisation (our choice; Playground's Panda tasks have none):
        # link masses x U(0.9, 1.1), the position servos' gains x U(0.9, 1.1).
        k_m, k_g = jax.random.split(key)
        mass = m.body_mass * jax.random.uniform(k_m, m.body_mass.shape, minval=0.9, maxval=1.1)
        gain = jax.random.uniform(k_g, (m.nu,), minval=0.9, maxval=1.1)
        return {"body_mass": mass,
                "actuator_gainprm": m.actuator_gainprm.at[:, 0].multiply(gain),
                "actuator_biasprm": m.actuator_biasprm.at[:, 1].multiply(gain)}

    def randomise(self, key, d):
        bounds = (FREQ_XY, FREQ_XY, FREQ_Z, PHASE, PHASE)
        params = {name: jax.random.uniform(k, (), minval=a, maxval=b)
                  for name, k, (a, b) in zip(TRAJ_KEYS, jax.random.split(key, 5), bounds)}
        return d, {}, {"traj_params": params, "prev_ctrl": d.ctrl}

    def control(self, action, prev, xp):
        return xp.clip(prev.data.ctrl + ACTION_SCALE * action, self.lo, self.hi)

    def targets(self, count, prev, xp):
        t = count * CTRL_DT
        pos, vel = target(t, prev.info["traj_params"], xp)
        return {"mocap_pos": (self.mocap, pos)}, {"target_pos": pos, "target_vel": vel, "time": t}

    def readings(self, d, now, xp):
        grip = d.site_xpos[self.gripper]
        dist = xp.linalg.norm(grip - now["target_pos"])
        return {"gripper_pos": grip, "gripper_target_dist": dist}

    def carry(self, prev, info, action, xp):
        cum = prev.info["cumulative_tracking_error"] + info["gripper_target_dist"]
        return {"prev_ctrl": prev.data.ctrl, "cumulative_tracking_error": cum,
                "tracking_steps": prev.info["tracking_steps"] + 1.0}

    def metric(self, info, failed, xp):
        return xp.stack([xp.where(failed, 1.0, info["gripper_target_dist"])])


def make(max_steps: int = MAX_STEPS, budget=None):
    panda = Panda(load_model())
    return mj.mujoco_task(
        panda, name=TASK_NAME, ctrl_dt=CTRL_DT, sim_dt=SIM_DT, max_steps=max_steps,
        description=("Panda arm: keep the gripper on a moving 3-D Lissajous target for 500 "
                     "steps; success = mean tracking error < 2 cm."),
        state_doc=STATE_DOC, default_observation=DEFAULT_OBSERVATION,
        default_reward=DEFAULT_REWARD, raw_fields=RAW_FIELDS, nested=NESTED,
        offline=offline_hints(panda.lo[:7], panda.hi[:7]), metric_size=1,
        sensors=SENSORS, robot_observation=ROBOT_OBSERVATION, sensor_messages=SENSOR_MESSAGES,
        error_name="mean_dist",  # eval_error, the tracking error (m): moves before success
        step_success=lambda total, n, last: total[0] / n < SUCCESS_DIST,
        constants={"ACTION_SCALE": ACTION_SCALE, "TARGET_SPEED": TARGET_SPEED,
                   "TARGET_RADIUS": TARGET_RADIUS, "SUCCESS_DIST": SUCCESS_DIST,
                   "TARGET_CENTER": jax.numpy.asarray(TARGET_CENTER, jax.numpy.float32)},
        # Reference (configs/panda_pick_and_track.yaml): 2048 envs, cascade 5 M, full 15 M,
        # 3 seeds, no cascade cut; unroll 10, 32 minibatches, 8 epochs.
        budget=budget or Budget(cascade_steps=5_000_000, full_steps=15_000_000,
                                cascade_threshold=0.0, seeds=3, num_envs=2048, num_steps=10,
                                eval_episodes=64, chunks=10),
        # configs/panda_pick_and_track.yaml lines 14-43 (training)
        **mj.brax_training(lr=5e-4, ent_coef=0.015, max_grad_norm=1.0, num_envs=2048, unroll=10,
                           batch_size=1024, num_minibatches=32, epochs=8, policy=(32, 32, 32, 32),
                           value=(256, 256, 256, 256, 256), num_evals=20),
    )


__getattr__ = mj.lazy_task(make)
