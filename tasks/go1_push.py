"""go1-push: a Unitree Go1 stands at the origin while horizontal pushes hit its torso.

Numbers from the paper's reference implementation (Go1PushRecovery):
control dt 0.02 s over 5 physics steps of 0.004 s; PD gains Kp 35, Kd 0.5; action =
joint offsets from the home pose x 0.5 rad; a push of 150-400 N in a uniformly random
horizontal direction (plus 0.1 x its size upward) every 75 control steps (1.5 s) for
5 steps (0.1 s), the first at step 75; 500 control steps (10 s); the episode ends when
the body's up-vector z < 0.3. Success: survived all 500 steps and the mean horizontal
distance from the origin over the episode < 10 cm.

Difference from the reference: ``info["push_force"]`` is the force being applied
now (zero between pushes, as the paper's task text for the LLM says), where the
reference kept the last push's vector. Push directions and sizes are drawn at reset
(``sim["plan"]``), so a native MuJoCo rollout replays the same episode.
"""

import math

import jax
import jax.numpy as jnp

from limen.authoring import mujoco as mj
from limen.core.task import Budget

TASK_NAME = "go1-push"
CTRL_DT, SIM_DT = 0.02, 0.004
KP, KD = 35.0, 0.5
ACTION_SCALE = 0.5
PUSH_INTERVAL, PUSH_DURATION = 75, 5
PUSH_MIN, PUSH_MAX = 150.0, 400.0
PUSH_UP = 0.1  # vertical component, as a fraction of the push's size
MAX_STEPS = 500
FALLEN_UP_Z = 0.3
SUCCESS_DIST = 0.10
N_PUSHES = MAX_STEPS // PUSH_INTERVAL  # pushes start at steps 75, 150, ..., 450

RAW_FIELDS = {  # name -> shape of state.info's entries in a raw record (after state.data's)
    "gyro": (3,), "gravity": (3,), "local_linvel": (3,), "upvector": (3,),
    "pos_xy": (2,), "height": (), "heading": (), "push_force": (3,), "last_act": (12,),
    "step_count": ((), "int32"),  # an int on the wire (Int32MultiArray): phi must know
    "push_count": (), "cum_pos_error": (),
}

STATE_DOC = mj.doc_head("Unitree Go1") + """\
| `state.data.qpos` | (19,) | [x, y, z, qw, qx, qy, qz, 12 joint angles] (legs FR, FL, RR, RL x hip, thigh, calf) |
| `state.data.qvel` | (18,) | [vx, vy, vz (world), wx, wy, wz (body), 12 joint velocities] |
| `state.data.ctrl` | (12,) | current PD joint targets = DEFAULT_POSE + ACTION_SCALE * action |
| `state.data.actuator_force` | (12,) | joint torques (N m) |
| `state.info["gravity"]` | (3,) | gravity direction in the body frame ([0, 0, -1] upright) |
| `state.info["gyro"]` | (3,) | body angular velocity (rad/s, IMU) |
| `state.info["local_linvel"]` | (3,) | body-frame linear velocity (m/s) |
| `state.info["upvector"]` | (3,) | body up-axis in the world; `upvector[2] < 0.3` ends the episode |
| `state.info["pos_xy"]` | (2,) | horizontal offset from the origin (m), the point to hold |
| `state.info["height"]` | () | trunk height (m), about 0.278 standing |
| `state.info["heading"]` | () | yaw (rad); the start heading is 0 |
| `state.info["push_force"]` | (3,) | push being applied now (N; 150-400 N horizontal, zero between pushes) |
| `state.info["last_act"]` | (12,) | previous action |
| `state.info["step_count"]` | () int32 | control steps taken (episode ends at MAX_STEPS = 500) |
| `state.info["push_count"]` | () | pushes so far |
| `state.info["cum_pos_error"]` | () | sum of distances from the origin so far |
Pushes start every PUSH_INTERVAL = 75 steps (first at 75) and last PUSH_DURATION = 5 steps.
Actions: 12 continuous values in [-1, 1] (clipped), joint offsets from DEFAULT_POSE x 0.5 rad.
Constants defined for you: DEFAULT_POSE (12,), ACTION_SCALE, CTRL_DT = 0.02, MAX_STEPS,
PUSH_INTERVAL, PUSH_DURATION, STANDING_HEIGHT, SUCCESS_DIST = 0.1.
Success: not fallen for all 500 steps and mean |pos_xy| < 0.1 m.
"""

# The raw proprioceptive state (52 values), as the reference environment observes.
DEFAULT_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    info = state.info
    return jnp.concatenate([
        info["local_linvel"],
        info["gyro"],
        info["gravity"],
        state.data.qpos[7:] - DEFAULT_POSE,
        state.data.qvel[6:],
        info["last_act"],
        info["pos_xy"],
        jnp.reshape(info["height"], (1,)),
        jnp.reshape(info["heading"], (1,)),  # error from the start heading, 0
        info["push_force"] / 100.0,
    ])
'''

# Sparse success: 1 on each step that meets the success condition (upright, within 10 cm).
DEFAULT_REWARD = '''\
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    upright = next_state.info["upvector"][2] >= 0.3
    near = jnp.linalg.norm(next_state.info["pos_xy"]) < SUCCESS_DIST
    return jnp.where(upright & near, 1.0, 0.0)
'''

# Hints for the offline mutator (limen/mutators/mujoco_genes.py): features φ may concatenate
# (name -> size, expression) and reward terms R may sum (name -> weight, expression or
# potential); the first ten features are the default φ. φ reads one state, which keeps no
# history beyond last_act and the running sums, so there are no stacked-history features.
_I, _N = 'state.info', 'next_state.info'
_UP = f'({_N}["upvector"][2] >= 0.3)'  # not fallen (FALLEN_UP_Z)
_ACT = 'jnp.clip(action, -1.0, 1.0)'
OFFLINE = {
    "features": {
        "linvel": (3, f'{_I}["local_linvel"]'),
        "gyro": (3, f'{_I}["gyro"]'),
        "gravity": (3, f'{_I}["gravity"]'),
        "joint_pos": (12, 'state.data.qpos[7:] - DEFAULT_POSE'),
        "joint_vel": (12, 'state.data.qvel[6:]'),
        "last_act": (12, f'{_I}["last_act"]'),
        "pos_xy": (2, f'{_I}["pos_xy"]'),
        "height": (1, f'{_I}["height"]'),
        "heading": (1, f'{_I}["heading"]'),
        "push_force": (3, f'{_I}["push_force"] / 100.0'),
        "upvector": (3, f'{_I}["upvector"]'),
        "tilt": (1, f'jnp.linalg.norm({_I}["gravity"][:2])'),
        "heading_sincos": (2, f'jnp.stack([jnp.sin({_I}["heading"]), jnp.cos({_I}["heading"])])'),
        "height_error": (1, f'({_I}["height"] - STANDING_HEIGHT) * 10.0'),
        "drift_dist": (1, f'jnp.linalg.norm({_I}["pos_xy"]) / SUCCESS_DIST'),
        "drift_body": (2, 'body_xy(state.info) / SUCCESS_DIST'),
        "mean_drift": (1, f'{_I}["cum_pos_error"] / jnp.maximum({_I}["step_count"], 1) '
                          '/ SUCCESS_DIST'),
        "world_vel": (3, 'state.data.qvel[:3]'),
        "torque": (12, 'state.data.actuator_force / 20.0'),
        "ctrl_error": (12, 'state.data.ctrl - state.data.qpos[7:]'),
        "push_dir": (3, f'{_I}["push_force"] / '
                        f'jnp.maximum(jnp.linalg.norm({_I}["push_force"]), 1.0)'),
        "push_active": (1, f'(jnp.linalg.norm({_I}["push_force"]) > 0).astype(jnp.float32)'),
        "push_phase": (2, 'push_phase(state.info)'),
        "time": (1, f'{_I}["step_count"] / MAX_STEPS'),
    },
    "terms": {
        "success": (1.0, f'jnp.where({_UP} & (jnp.linalg.norm({_N}["pos_xy"]) < SUCCESS_DIST), '
                         '1.0, 0.0)'),
        "alive": (0.5, f'{_UP}.astype(jnp.float32)'),
        "fall": (5.0, f'-(~{_UP}).astype(jnp.float32)'),
        "upright": (0.5, f'{_N}["upvector"][2]'),
        "tilt": (1.0, f'-jnp.sum(jnp.square({_N}["gravity"][:2]))'),
        "height": (20.0, f'-jnp.square({_N}["height"] - STANDING_HEIGHT)'),
        "drift": (0.5, f'-jnp.linalg.norm({_N}["pos_xy"]) / SUCCESS_DIST'),
        "drift_kernel": (1.0, f'jnp.exp(-jnp.sum(jnp.square({_N}["pos_xy"])) / SUCCESS_DIST ** 2)'),
        "drift_progress": (2.0, {"potential": '-jnp.linalg.norm(s.info["pos_xy"]) / SUCCESS_DIST'}),
        "upright_progress": (1.0, {"potential": 's.info["upvector"][2]'}),
        "linvel": (0.5, f'-jnp.sum(jnp.square({_N}["local_linvel"][:2]))'),
        "vz": (0.5, f'-jnp.square({_N}["local_linvel"][2])'),
        "angvel": (0.05, f'-jnp.sum(jnp.square({_N}["gyro"][:2]))'),
        "heading": (0.1, f'-jnp.square({_N}["heading"])'),
        "action_rate": (0.01, f'-jnp.sum(jnp.square({_ACT} - {_I}["last_act"]))'),
        "action": (0.005, f'-jnp.sum(jnp.square({_ACT}))'),
        "torque": (1e-4, '-jnp.sum(jnp.square(next_state.data.actuator_force))'),
        "energy": (2e-4, '-jnp.sum(jnp.abs(next_state.data.actuator_force '
                         '* next_state.data.qvel[6:]))'),
        "pose": (0.1, '-jnp.sum(jnp.square(next_state.data.qpos[7:] - DEFAULT_POSE))'),
        "joint_vel": (1e-4, '-jnp.sum(jnp.square(next_state.data.qvel[6:]))'),
    },
    "default": {"obs": ["linvel", "gyro", "gravity", "joint_pos", "joint_vel", "last_act",
                        "pos_xy", "height", "heading", "push_force"],
                "reward": {"success": 1.0}},
    "helpers": '''\
def body_xy(info):
    # the offset from the origin in the body's heading frame (forward, left)
    c, s = jnp.cos(info["heading"]), jnp.sin(info["heading"])
    x, y = info["pos_xy"][0], info["pos_xy"][1]
    return jnp.stack([c * x + s * y, -s * x + c * y])


def push_phase(info):
    # where the step is in the push cycle (a push starts at phase 0)
    angle = 2.0 * jnp.pi * (info["step_count"] % PUSH_INTERVAL) / PUSH_INTERVAL
    return jnp.stack([jnp.sin(angle), jnp.cos(angle)])
''',
}


# The robot's sensors (robot mode, --observe robot: φ reads only these, as state.sensors).
# Gaussian noise with the std of MuJoCo Playground's Go1 observation noise, which draws
# U(-s, s) (std s/sqrt(3)) with s = joint_pos 0.03, joint_vel 1.5, gyro 0.2, gravity 0.05,
# linvel 0.1 (mujoco_playground/_src/locomotion/go1/joystick.py, lines 42-49). Our choices,
# no spec behind them: the torque estimate's noise and bias (from motor current), the gyro
# bias, and the estimator's drift (odometry position 1 cm and heading 0.005 rad per
# sqrt(s), about 3 cm and 0.016 rad over an episode) and its velocity bias.
_S3 = 3 ** 0.5
SENSORS = {
    "joint_pos": mj.Sensor((12,), lambda s, xp: s.data.qpos[7:], noise=0.03 / _S3,
                           doc="joint encoders (rad), legs FR, FL, RR, RL x hip, thigh, calf"),
    "joint_vel": mj.Sensor((12,), lambda s, xp: s.data.qvel[6:], noise=1.5 / _S3,
                           doc="joint velocities (rad/s)"),
    "joint_torque": mj.Sensor((12,), lambda s, xp: s.data.actuator_force, noise=0.5, bias=0.3,
                              doc="motor torque estimates (N m)"),
    "gyro": mj.Sensor((3,), lambda s, xp: s.info["gyro"], noise=0.2 / _S3, bias=0.01,
                      doc="IMU angular velocity, body frame (rad/s)"),
    "gravity": mj.Sensor((3,), lambda s, xp: s.info["gravity"], noise=0.05 / _S3,
                         doc="IMU gravity direction, body frame ([0, 0, -1] upright)"),
    "last_act": mj.Sensor((12,), lambda s, xp: s.info["last_act"],
                          doc="the previous action (the controller's own)"),
    "body_vel": mj.Sensor((3,), lambda s, xp: s.info["local_linvel"], noise=0.1 / _S3,
                          bias=0.02, doc="estimated body-frame linear velocity (m/s)"),
    "odom_xy": mj.Sensor((2,), lambda s, xp: s.info["pos_xy"], noise=0.005, drift=0.01,
                         doc="odometry: offset from the start point (m)"),
    "heading": mj.Sensor((), lambda s, xp: s.info["heading"], noise=0.005, drift=0.005,
                         doc="odometry: yaw from the start heading (rad)"),
}

# How a Go1's driver and state estimator publish those sensors (robot mode's standard ROS
# messages, limen/rosio/sensor_msgs.py): message -> (ROS type, {message field: sensor}).
# The IMU's accelerometer carries the gravity direction (-9.81 m/s^2 x it, at rest);
# last_act is no message: the robot-side node knows the action it sent.
SENSOR_MESSAGES = {
    "joint_states": ("sensor_msgs/JointState",
                     {"position": "joint_pos", "velocity": "joint_vel", "effort": "joint_torque"}),
    "imu": ("sensor_msgs/Imu", {"angular_velocity": "gyro", "gravity": "gravity"}),
    "odom": ("nav_msgs/Odometry",
             {"position_xy": "odom_xy", "yaw": "heading", "linear_velocity": "body_vel"}),
}

# Robot mode's default φ: what the robot senses, as the sim default minus the push, the
# trunk height and the true position and velocity (48 values).
ROBOT_OBSERVATION = '''\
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
'''

_S = 'state.sensors'
OFFLINE["robot_features"] = {  # besides each sensor as it reads (limen/core/mode.py)
    "joint_offset": (12, f'{_S}["joint_pos"] - DEFAULT_POSE'),
    "torque_scaled": (12, f'{_S}["joint_torque"] / 20.0'),
    "tilt": (1, f'jnp.linalg.norm({_S}["gravity"][:2])'),
    "heading_sincos": (2, f'jnp.stack([jnp.sin({_S}["heading"]), jnp.cos({_S}["heading"])])'),
    "drift_dist": (1, f'jnp.linalg.norm({_S}["odom_xy"]) / SUCCESS_DIST'),
    "drift_body": (2, f'jnp.stack([jnp.cos({_S}["heading"]) * {_S}["odom_xy"][0] + '
                      f'jnp.sin({_S}["heading"]) * {_S}["odom_xy"][1], '
                      f'-jnp.sin({_S}["heading"]) * {_S}["odom_xy"][0] + '
                      f'jnp.cos({_S}["heading"]) * {_S}["odom_xy"][1]]) / SUCCESS_DIST'),
    "ctrl_error": (12, f'DEFAULT_POSE + ACTION_SCALE * {_S}["last_act"] - {_S}["joint_pos"]'),
}
OFFLINE["robot_default"] = ["body_vel", "gyro", "gravity", "joint_offset", "joint_vel",
                            "last_act", "odom_xy", "heading"]
# How each sim-mode feature reads on the robot (--seed-from a sim-mode run,
# limen/mutators/port.py): None where no sensor measures it (the push, the true height,
# the world-frame velocity, the episode clock and what derives from them).
OFFLINE["robot_port"] = {
    "linvel": "body_vel", "gyro": "gyro", "gravity": "gravity", "joint_pos": "joint_offset",
    "joint_vel": "joint_vel", "last_act": "last_act", "pos_xy": "odom_xy", "height": None,
    "heading": "heading", "push_force": None, "upvector": None, "tilt": "tilt",
    "heading_sincos": "heading_sincos", "height_error": None, "drift_dist": "drift_dist",
    "drift_body": "drift_body", "mean_drift": None, "world_vel": None,
    "torque": "torque_scaled", "ctrl_error": "ctrl_error", "push_dir": None,
    "push_active": None, "push_phase": None, "time": None,
}


def load_model():
    """Playground's scene with feet-floor contacts only and the menagerie Go1, with the
    task's PD gains (MJX runs it with ``impl="jax"``)."""
    model = mj.playground_model("locomotion/go1/xmls", "scene_mjx_feetonly_flat_terrain.xml",
                                "unitree_go1")
    model.opt.ccd_iterations = 20  # as Playground's Go1 environments set it
    model.dof_damping[6:] = KD
    model.actuator_gainprm[:, 0], model.actuator_biasprm[:, 1] = KP, -KP
    return model


def _push(step_count, plan, prev, xp):
    """The push applied at control step ``step_count`` (1-based) and the pushes so far."""
    phase = step_count % PUSH_INTERVAL
    index = xp.clip(step_count // PUSH_INTERVAL - 1, 0, N_PUSHES - 1)
    active = (phase < PUSH_DURATION) & (step_count >= PUSH_INTERVAL)
    force = xp.where(active, plan[index], xp.zeros(3))
    starts = (phase == 0) & (step_count >= PUSH_INTERVAL)
    return force, prev + starts


class Go1(mj.Hooks):
    """PD targets around the home pose, pushes on the trunk, a fall when tipped over."""

    sensors = ("gyro", "local_linvel", "upvector")

    def __init__(self, model):
        super().__init__(model)
        home = model.keyframe("home").qpos.copy()
        self.default_pose, self.origin, self.standing = home[7:], home[:2], float(home[2])
        self.torso, self.imu = model.body("trunk").id, model.site("imu").id
        self.floor = model.geom("floor").id

    def dynamics(self, key, m):
        # Robot mode's randomisation, as MuJoCo Playground's Go1 (its
        # _src/locomotion/go1/randomize.py, lines 27-65): floor friction U(0.4, 1.0), link
        # masses x U(0.9, 1.1), the trunk + U(-1, 1) kg; and (our choice) motor strength,
        # the PD gains x U(0.9, 1.1).
        k_f, k_m, k_t, k_kp = jax.random.split(key, 4)
        friction = m.geom_friction.at[self.floor, 0].set(jax.random.uniform(k_f, (), minval=0.4,
                                                                            maxval=1.0))
        mass = m.body_mass * jax.random.uniform(k_m, m.body_mass.shape, minval=0.9, maxval=1.1)
        mass = mass.at[self.torso].add(jax.random.uniform(k_t, (), minval=-1.0, maxval=1.0))
        kp = jax.random.uniform(k_kp, (), minval=0.9, maxval=1.1)
        return {"geom_friction": friction, "body_mass": mass,
                "actuator_gainprm": m.actuator_gainprm.at[:, 0].multiply(kp),
                "actuator_biasprm": m.actuator_biasprm.at[:, 1].multiply(kp)}

    def randomise(self, key, d):
        k_dir, k_mag = jax.random.split(key)
        angle = jax.random.uniform(k_dir, (N_PUSHES,), minval=0.0, maxval=2 * math.pi)
        size = jax.random.uniform(k_mag, (N_PUSHES,), minval=PUSH_MIN, maxval=PUSH_MAX)
        plan = jnp.stack([jnp.cos(angle), jnp.sin(angle), jnp.full_like(angle, PUSH_UP)],
                         -1) * size[:, None]
        return d, {"plan": plan}, {}

    def control(self, action, prev, xp):
        return self.default_pose + ACTION_SCALE * action

    def forces(self, count, prev, xp):
        force, pushes = _push(count, prev.sim["plan"], prev.info["push_count"], xp)
        return {"xfrc_applied": (self.torso, force)}, {"push_force": force, "push_count": pushes}

    def readings(self, d, now, xp):  # besides the sensors
        return {"gravity": d.site_xmat[self.imu].reshape(3, 3).T @ xp.array([0.0, 0.0, -1.0]),
                "pos_xy": d.qpos[0:2] - self.origin, "height": d.qpos[2],
                "heading": mj.yaw(d.qpos[3:7], xp)}

    def carry(self, prev, info, action, xp):
        dist = xp.linalg.norm(info["pos_xy"])
        return {"last_act": action, "cum_pos_error": prev.info["cum_pos_error"] + dist}

    def failed(self, info, xp):
        return info["upvector"][2] < FALLEN_UP_Z

    def metric(self, info, failed, xp):
        return xp.stack([xp.linalg.norm(info["pos_xy"]), failed.astype(xp.float32)])


def make(max_steps: int = MAX_STEPS, budget=None):
    """Build the task (``max_steps`` below 500 only for tests)."""
    go1 = Go1(load_model())
    return mj.mujoco_task(
        go1, name=TASK_NAME, ctrl_dt=CTRL_DT, sim_dt=SIM_DT, max_steps=max_steps,
        description=("Go1 quadruped: stand at the origin through 150-400 N pushes every 1.5 s; "
                     "success = survive 500 steps with mean distance from the origin < 10 cm."),
        state_doc=STATE_DOC, default_observation=DEFAULT_OBSERVATION,
        default_reward=DEFAULT_REWARD, raw_fields=RAW_FIELDS, offline=OFFLINE, metric_size=2,
        sensors=SENSORS, robot_observation=ROBOT_OBSERVATION, sensor_messages=SENSOR_MESSAGES,
        error_name="mean_dist",  # eval_error, distance from the origin (m): moves before success
        step_success=lambda total, n, last: (last[1] == 0) & (total[0] / n < SUCCESS_DIST),
        constants={"DEFAULT_POSE": jnp.asarray(go1.default_pose, jnp.float32),
                   "ACTION_SCALE": ACTION_SCALE, "PUSH_INTERVAL": PUSH_INTERVAL,
                   "PUSH_DURATION": PUSH_DURATION, "STANDING_HEIGHT": go1.standing,
                   "SUCCESS_DIST": SUCCESS_DIST},
        # Reference (configs/go1_push_recovery.yaml): 4096 envs, cascade 6 M, full 30 M steps,
        # 3 seeds, threshold 0.01. Our gate is later and reads episode length: in the first
        # ungated run every candidate had success 0 at 6 M, the best (0.885 at 30 M) included,
        # and at 12 M all survived >= 158 of 500 steps (results/README.md, runs/go1-push).
        budget=budget or Budget(cascade_steps=12_000_000, full_steps=30_000_000,
                                cascade_metric="eval_length", cascade_threshold=130.0,
                                seeds=3, num_envs=4096, num_steps=20,
                                eval_episodes=64, chunks=10),
        # configs/go1_push_recovery.yaml lines 14-43 (training)
        **mj.brax_training(lr=3e-4, ent_coef=0.01, max_grad_norm=1.0, num_envs=4096, unroll=20,
                           batch_size=256, num_minibatches=32, epochs=4,
                           policy=(512, 256, 128), value=(512, 256, 128), num_evals=20),
    )


__getattr__ = mj.lazy_task(make)
