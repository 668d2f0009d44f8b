"""reacher-reach: a 2-link planar arm brings its fingertip onto a random target and holds it.

A MuJoCo task small enough to evolve on a laptop CPU (a candidate's 3 seeds train in
about a minute on 2 cores). The model is dm_control's two-link reacher as MuJoCo
Playground ships it (``dm_control_suite/xmls/reacher.xml``: two hinge joints of 0.12 m
links, torque motors of gear 0.05 with controls in [-1, 1], contacts off), read from the
installed package without importing it; MJX runs it with ``impl="jax"``.

As in dm_control's reacher, every episode starts with the shoulder at U[-pi, pi], the
wrist at U[-160, 160] deg, both at rest, and a target at radius U[0.05, 0.20] m and angle
U[0, 2 pi) around the shoulder. Differences, for a CPU budget: control dt 0.02 s over
2 physics steps of 0.01 s (dm_control: one of 0.02 s; Playground: four of 0.005 s);
no constraints (contacts are off in the XML already; the wrist's +-160 deg limit goes
too, as MJX's constraint solver for it doubled the step's compile time on 2 CPU cores,
42 s -> 16-22 s, and its run time); episodes of 100 control steps (2 s; dm_control:
1000); a binary trajectory-level
success, where dm_control sums a per-step reward: the fingertip is within
SUCCESS_RADIUS of the target's centre for each of the last HOLD_STEPS steps (the arm
must arrive and stop, not swing through). SUCCESS_RADIUS = target radius + fingertip
radius, the "touching" distance of dm_control's reward, with a 3 cm target (between
reacher-easy's 5 cm and reacher-hard's 1.5 cm).

The readings (fingertip position and velocity) are the arm's forward kinematics from
qpos and qvel with the link offsets read from the model, so they hold for the state
after the step, on numpy or jax.numpy alike (:meth:`Reacher.readings`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from limen.authoring import mujoco as mj
from limen.core.task import Budget

TASK_NAME = "reacher-reach"
CTRL_DT, SIM_DT = 0.02, 0.01
MAX_STEPS = 100
HOLD_STEPS = 20
TARGET_SIZE, FINGER_SIZE = 0.03, 0.01
SUCCESS_RADIUS = TARGET_SIZE + FINGER_SIZE
TARGET_RADIUS = (0.05, 0.20)  # distance of the target from the shoulder (m)

RAW_FIELDS = {  # name -> shape of state.info's entries in a raw record (after state.data's)
    "target_pos": (2,), "finger_pos": (2,), "finger_vel": (2,), "to_target": (2,),
    "dist": (), "inside_steps": (), "step_count": (),
}

STATE_DOC = mj.doc_head("dm_control's two-link planar reacher", info="values") + """\
| `state.data.qpos` | (2,) | shoulder, wrist angles (rad, unbounded; the wrist starts within +-160 deg) |
| `state.data.qvel` | (2,) | their angular velocities (rad/s) |
| `state.data.ctrl` | (2,) | the torque commands now applied (the last action, in [-1, 1]) |
| `state.data.actuator_force` | (2,) | joint torques (N m) = 0.05 * ctrl |
| `state.info["target_pos"]` | (2,) | the target's centre in the plane (m), fixed for the episode |
| `state.info["finger_pos"]` | (2,) | the fingertip (m); the shoulder is at the origin |
| `state.info["finger_vel"]` | (2,) | the fingertip's velocity (m/s) |
| `state.info["to_target"]` | (2,) | target_pos - finger_pos (m) |
| `state.info["dist"]` | () | its length (m) |
| `state.info["inside_steps"]` | () | consecutive steps up to now with dist < SUCCESS_RADIUS |
| `state.info["step_count"]` | () float | control steps taken (episode: MAX_STEPS = 100) |
Both links are 0.12 m long; targets lie 0.05-0.20 m from the shoulder. Actions: 2 torques in
[-1, 1] (clipped), shoulder and wrist, held for CTRL_DT = 0.02 s.
Constants defined for you: CTRL_DT, MAX_STEPS = 100, HOLD_STEPS = 20, SUCCESS_RADIUS = 0.04.
Success: dist < SUCCESS_RADIUS on each of the episode's last HOLD_STEPS steps.
"""

# Deliberately plain, as the paper's defaults are: the raw joint state and the target.
DEFAULT_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    return jnp.concatenate([
        state.data.qpos,
        state.data.qvel,
        state.info["target_pos"],
    ])
'''

# Sparse success: 1 on each step the fingertip touches the target.
DEFAULT_REWARD = '''\
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.where(next_state.info["dist"] < SUCCESS_RADIUS, 1.0, 0.0)
'''

# Hints for the offline mutator (limen/mutators/mujoco_genes.py): features φ may
# concatenate, name -> (size, expression over `state`), and reward terms R may sum,
# name -> (starting weight, expression over state, action, next_state, or a potential
# over `s`). The first three features in order are the default φ.
_I, _N = 'state.info', 'next_state.info'
_D = f'{_N}["dist"]'
_ACT = 'jnp.clip(action, -1.0, 1.0)'
_NEAR = f'jnp.exp(-jnp.square({_D}) / (2.0 * SUCCESS_RADIUS) ** 2)'  # 1 on the target
OFFLINE = {
    "features": {
        "joint_pos": (2, 'state.data.qpos'),
        "joint_vel": (2, 'state.data.qvel'),
        "target_pos": (2, f'{_I}["target_pos"]'),
        "joint_sincos": (4, 'jnp.concatenate([jnp.sin(state.data.qpos), '
                            'jnp.cos(state.data.qpos)])'),
        "finger_pos": (2, f'{_I}["finger_pos"] / 0.1'),
        "finger_vel": (2, f'{_I}["finger_vel"]'),
        "to_target": (2, f'{_I}["to_target"] / 0.1'),
        "dist": (1, f'{_I}["dist"] / SUCCESS_RADIUS'),
        "direction": (2, f'{_I}["to_target"] / jnp.maximum({_I}["dist"], 1e-3)'),
        "inside": (1, f'({_I}["dist"] < SUCCESS_RADIUS).astype(jnp.float32)'),
        "hold": (1, f'{_I}["inside_steps"] / HOLD_STEPS'),
        "last_action": (2, 'state.data.ctrl'),
        "time": (1, f'{_I}["step_count"] / MAX_STEPS'),
        "target_polar": (3, 'target_polar(state.info)'),
    },
    "terms": {
        "success": (1.0, f'jnp.where({_D} < SUCCESS_RADIUS, 1.0, 0.0)'),
        "neg_dist": (10.0, f'-{_D}'),
        "near": (1.0, _NEAR),
        "wide": (0.5, f'jnp.exp(-jnp.square({_D}) / 0.1 ** 2)'),
        "approach": (20.0, {"potential": '-s.info["dist"]'}),
        "settle": (0.5, f'-{_NEAR} * jnp.sum(jnp.square({_N}["finger_vel"]))'),
        "speed": (0.05, f'-jnp.sum(jnp.square({_N}["finger_vel"]))'),
        "hold": (0.5, f'jnp.minimum({_N}["inside_steps"] / HOLD_STEPS, 1.0)'),
        "action": (0.05, f'-jnp.sum(jnp.square({_ACT}))'),
        "action_rate": (0.05, f'-jnp.sum(jnp.square({_ACT} - state.data.ctrl))'),
        "joint_vel": (0.01, '-jnp.sum(jnp.square(next_state.data.qvel))'),
    },
    "default": {"obs": ["joint_pos", "joint_vel", "target_pos"], "reward": {"success": 1.0}},
    "helpers": '''\
def target_polar(info):
    # the target's distance from the shoulder (/0.1 m) and its bearing (sin, cos)
    x, y = info["target_pos"][0], info["target_pos"][1]
    r = jnp.sqrt(x * x + y * y)
    return jnp.stack([r / 0.1, y / jnp.maximum(r, 1e-6), x / jnp.maximum(r, 1e-6)])
''',
    "gamma": 0.99,  # the task's PPO discount
}


# The robot's sensors (robot mode, --observe robot: φ reads only these, as state.sensors).
# dm_control's reacher has no sensor noise; these stds are our choice, for a small
# hobby arm: encoders 0.005 rad, velocities 0.05 rad/s, the fingertip by forward
# kinematics with the error that gives at 0.24 m (~1 mm). The target is commanded
# (exact), and so are the torques (the last action).
SENSORS = {
    "joint_pos": mj.Sensor((2,), lambda s, xp: s.data.qpos, noise=0.005,
                           doc="shoulder, wrist encoders (rad)"),
    "joint_vel": mj.Sensor((2,), lambda s, xp: s.data.qvel, noise=0.05,
                           doc="their velocities (rad/s)"),
    "target_pos": mj.Sensor((2,), lambda s, xp: s.info["target_pos"],
                            doc="the commanded target (m)"),
    "finger_pos": mj.Sensor((2,), lambda s, xp: s.info["finger_pos"], noise=0.001,
                            doc="the fingertip, by forward kinematics (m)"),
    "finger_vel": mj.Sensor((2,), lambda s, xp: s.info["finger_vel"], noise=0.01,
                            doc="its velocity, by the Jacobian (m/s)"),
    "last_act": mj.Sensor((2,), lambda s, xp: s.data.ctrl, doc="the torques commanded"),
}

# How the arm's driver publishes those sensors (robot mode's standard ROS messages,
# limen/rosio/sensor_msgs.py): message -> (ROS type, {message field: sensor}); points in
# the plane have z = 0. last_act is no message: the robot-side node knows what it sent.
SENSOR_MESSAGES = {
    "joint_states": ("sensor_msgs/JointState", {"position": "joint_pos", "velocity": "joint_vel"}),
    "target": ("geometry_msgs/PointStamped", {"point": "target_pos"}),
    "fingertip": ("geometry_msgs/PointStamped", {"point": "finger_pos"}),
    "fingertip_velocity": ("geometry_msgs/Vector3Stamped", {"vector": "finger_vel"}),
}

ROBOT_OBSERVATION = '''\
import jax.numpy as jnp


def get_observation(state):
    s = state.sensors
    return jnp.concatenate([s["joint_pos"], s["joint_vel"], s["target_pos"]])
'''

_S = 'state.sensors'
_TO = f'({_S}["target_pos"] - {_S}["finger_pos"])'
OFFLINE["robot_features"] = {  # besides each sensor as it reads (limen/core/mode.py)
    "joint_sincos": (4, f'jnp.concatenate([jnp.sin({_S}["joint_pos"]), '
                        f'jnp.cos({_S}["joint_pos"])])'),
    "to_target": (2, f'{_TO} / 0.1'),
    "dist": (1, f'jnp.linalg.norm({_TO}) / SUCCESS_RADIUS'),
    "direction": (2, f'{_TO} / jnp.maximum(jnp.linalg.norm({_TO}), 1e-3)'),
    "inside": (1, f'(jnp.linalg.norm({_TO}) < SUCCESS_RADIUS).astype(jnp.float32)'),
}
OFFLINE["robot_default"] = ["joint_pos", "joint_vel", "target_pos"]
# How each sim-mode feature reads on the robot (--seed-from a sim-mode run,
# limen/mutators/port.py); the fingertip's sensors read in metres where the sim feature
# divides by 0.1, which PPO's observation normalisation makes no matter. None: no sensor.
OFFLINE["robot_port"] = {
    "joint_pos": "joint_pos", "joint_vel": "joint_vel", "target_pos": "target_pos",
    "joint_sincos": "joint_sincos", "finger_pos": "finger_pos", "finger_vel": "finger_vel",
    "to_target": "to_target", "dist": "dist", "direction": "direction", "inside": "inside",
    "hold": None, "last_action": "last_act", "time": None, "target_polar": None,
}


def load_model():
    """The reacher MjModel without constraints and with the task's target size."""
    mujoco, _ = mj.require_mujoco()
    xmls = mj.playground_dir() / "dm_control_suite" / "xmls"
    model = mj.load_model(xmls / "reacher.xml", [(xmls / "common", "*.xml")])
    # No constraint rows: contacts are off in the XML, and the wrist's +-160 deg limit is
    # the only other constraint; MJX's solver for it doubles the step's compile on a CPU.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    model.geom_size[model.geom("target").id, 0] = TARGET_SIZE  # drawn as the success disc
    return model


class Reacher(mj.Hooks):
    """Torques from the actions; the fingertip's kinematics; the streak of steps on target."""

    def __init__(self, model):
        super().__init__(model)
        self.shoulder = int(model.jnt_qposadr[model.joint("shoulder").id])
        self.wrist = int(model.jnt_qposadr[model.joint("wrist").id])
        self.wrist_lo, self.wrist_hi = (float(x) for x in model.jnt_range[model.joint("wrist").id])
        self.target = int(model.body("target").mocapid[0])
        self.base = model.body("arm").pos[:2].copy()  # the shoulder, in the world
        self.upper = float(model.body("hand").pos[0])  # shoulder -> wrist (m)
        self.fore = float(model.body("finger").pos[0])  # wrist -> fingertip (m)
        finger = model.geom("finger").id
        assert abs(model.geom_size[finger, 0] - FINGER_SIZE) < 1e-9, "reacher.xml changed"

    def dynamics(self, key, m):
        # Robot mode's randomisation (our choice): link masses and motor strength x U(0.9, 1.1)
        k_m, k_g = jax.random.split(key)
        mass = m.body_mass * jax.random.uniform(k_m, m.body_mass.shape, minval=0.9, maxval=1.1)
        gain = jax.random.uniform(k_g, (m.nu,), minval=0.9, maxval=1.1)
        return {"body_mass": mass, "actuator_gainprm": m.actuator_gainprm.at[:, 0].multiply(gain)}

    def randomise(self, key, d):
        k0, k1, k2, k3 = jax.random.split(key, 4)
        qpos = d.qpos.at[self.shoulder].set(
            jax.random.uniform(k0, (), minval=-math.pi, maxval=math.pi))
        qpos = qpos.at[self.wrist].set(
            jax.random.uniform(k1, (), minval=self.wrist_lo, maxval=self.wrist_hi))
        angle = jax.random.uniform(k2, (), minval=0.0, maxval=2 * math.pi)
        radius = jax.random.uniform(k3, (), minval=TARGET_RADIUS[0], maxval=TARGET_RADIUS[1])
        xy = radius * jnp.stack([jnp.sin(angle), jnp.cos(angle)])  # as dm_control draws it
        return d.replace(qpos=qpos, mocap_pos=d.mocap_pos.at[self.target, :2].set(xy)), {}, {}

    def control(self, action, prev, xp):
        return action

    def readings(self, d, now, xp):
        q0, q1 = d.qpos[self.shoulder], d.qpos[self.wrist]
        w0, w1 = d.qvel[self.shoulder], d.qvel[self.wrist]
        a, b, up, fore = q0, q0 + q1, self.upper, self.fore
        finger = self.base + xp.stack([up * xp.cos(a) + fore * xp.cos(b),
                                       up * xp.sin(a) + fore * xp.sin(b)])
        vel = xp.stack([-up * xp.sin(a) * w0 - fore * xp.sin(b) * (w0 + w1),
                        up * xp.cos(a) * w0 + fore * xp.cos(b) * (w0 + w1)])
        target = d.mocap_pos[self.target, :2]
        to_target = target - finger
        return {"target_pos": target, "finger_pos": finger, "finger_vel": vel,
                "to_target": to_target, "dist": xp.sqrt(xp.sum(to_target * to_target))}

    def carry(self, prev, info, action, xp):
        inside = xp.where(info["dist"] < SUCCESS_RADIUS, prev.info["inside_steps"] + 1.0, 0.0)
        return {"inside_steps": inside}

    def metric(self, info, failed, xp):
        return xp.stack([xp.where(failed, 1.0, info["dist"]), info["inside_steps"]])


def score_raw(raw: dict, max_steps: int) -> dict:
    """Success from a recorded trajectory: ``raw[k]`` is (T+1, ...), states 0..T."""
    dist = np.asarray(raw["dist"], np.float64)[1:]
    steps = len(dist)
    finite = bool(np.all(np.isfinite(np.asarray(raw["qpos"]))))
    held = steps >= HOLD_STEPS and bool(np.all(dist[-HOLD_STEPS:] < SUCCESS_RADIUS))
    return {"success": bool(finite and steps >= max_steps and held),
            "final_dist": float(dist[-1]) if steps else float("inf"),
            "mean_dist": float(dist.mean()) if steps else float("inf"), "steps": steps}


def make(max_steps: int = MAX_STEPS, budget=None):
    """Build the task (``max_steps`` other than 100 only for tests)."""
    return mj.mujoco_task(
        Reacher(load_model()), name=TASK_NAME, ctrl_dt=CTRL_DT, sim_dt=SIM_DT,
        max_steps=max_steps, keyframe=None,
        description=("Two-link planar reacher (dm_control): bring the fingertip onto a random "
                     "target and hold it; success = within 4 cm for the last 20 of 100 steps."),
        state_doc=STATE_DOC, default_observation=DEFAULT_OBSERVATION,
        default_reward=DEFAULT_REWARD, raw_fields=RAW_FIELDS, offline=OFFLINE, metric_size=2,
        sensors=SENSORS, robot_observation=ROBOT_OBSERVATION, sensor_messages=SENSOR_MESSAGES,
        # eval_error, the mean fingertip-target distance (m), moves before success does
        step_success=lambda metric_sum, length, last: last[1] >= 1,  # touching the target now
        success=lambda metric_sum, length, last: (length >= max_steps) & (last[1] >= HOLD_STEPS),
        score_raw=score_raw,
        constants={"HOLD_STEPS": HOLD_STEPS, "SUCCESS_RADIUS": SUCCESS_RADIUS},
        budget=budget or Budget(cascade_steps=BUDGET_STEPS, full_steps=BUDGET_STEPS,
                                cascade_threshold=0.0, seeds=3, num_envs=NUM_ENVS,
                                num_steps=UNROLL, eval_episodes=64, chunks=CHUNKS),
        ppo=PPO,
    )


# The CPU budget: one candidate's 3 seeds in about a minute on 2 cores (README of
# results/mujoco-cpu has the measurements).
BUDGET_STEPS, NUM_ENVS, UNROLL, CHUNKS = 200_000, 64, 16, 4
PPO = {"lr": 3e-3, "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.0, "update_epochs": 4,
       "num_minibatches": 4, "hidden": (64, 64), "activation": "tanh"}


__getattr__ = mj.lazy_task(make)
