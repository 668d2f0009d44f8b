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

The model is Playground's ``mjx_single_cube.xml`` (the menagerie Panda with a cube
that this task leaves alone, so qpos is 16 long as in the paper); MJX, ``impl="jax"``.
"""

from __future__ import annotations

import math

import numpy as np

from limen_tasks import _mujoco as mj

TASK_NAME = "panda-track"
CTRL_DT, SIM_DT = 0.02, 0.005
N_SUBSTEPS = round(CTRL_DT / SIM_DT)
ACTION_SCALE = 0.04
MAX_STEPS = 500
TARGET_SPEED, TARGET_RADIUS = 0.35, 0.10
TARGET_CENTER = (0.45, 0.0, 0.18)
Z_AMPLITUDE = 0.7  # vertical radius, as a fraction of TARGET_RADIUS
FREQ_XY, FREQ_Z, PHASE = (1.0, 3.0), (0.8, 2.0), (0.0, 2 * math.pi)
SUCCESS_DIST = 0.02
TRAJ_KEYS = ("freq_x", "freq_y", "freq_z", "phase_x", "phase_y")

RAW_FIELDS = {  # name -> shape of one step's raw record (also state.data / state.info)
    "qpos": (16,), "qvel": (15,), "ctrl": (8,), "actuator_force": (8,),
    "target_pos": (3,), "target_vel": (3,), "gripper_pos": (3,), "gripper_target_dist": (),
    "step_count": (), "time": (), "prev_ctrl": (8,),
    "traj_params": (5,),  # freq_x, freq_y, freq_z, phase_x, phase_y (a dict in state.info)
    "cumulative_tracking_error": (), "tracking_steps": (),
}
NESTED = {"traj_params": TRAJ_KEYS}

STATE_DOC = """\
## The state your functions receive (Franka Emika Panda, MuJoCo MJX)
`state.data` (simulator arrays) and `state.info` (pre-computed values), JAX arrays:
| field | shape | meaning |
|---|---|---|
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
Write `get_observation(state)` -> 1-D float32 array (at most 512 values) and
`compute_reward(state, action, next_state)` -> float32 scalar, with `jax` and `jax.numpy as jnp`
only: no Python `if`/`while` on array values (use `jnp.where`), no numpy, no I/O.
Read only `state.data` and `state.info` (the same fields exist on the robot).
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

# Hints for the offline mutator (limen/mutators/mujoco_genes.py): features φ may
# concatenate, name -> (size, expression over `state`), and reward terms R may sum,
# name -> (starting weight, expression over state, action, next_state, or a potential
# over `s`). The first four features in order are the default φ. The gripper's
# velocity is not in one state (φ reads one state), so it is only a reward term, by
# finite difference over the transition.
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
        "gamma": 0.97,  # the task's PPO discount
    }


def load_model():
    pg, panda = mj.playground_dir(), mj.menagerie_dir("franka_emika_panda")
    xmls = pg / "manipulation" / "franka_emika_panda" / "xmls"
    model = mj.load_model(xmls / "mjx_single_cube.xml",
                          [(xmls, "*.xml"), (panda, "*.xml"), (panda / "assets", "*")])
    model.opt.timestep = SIM_DT
    return model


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


class _Model:
    def __init__(self, model):
        key = model.keyframe("home")
        self.home, self.home_ctrl = key.qpos.copy(), key.ctrl.copy()
        self.gripper = model.site("gripper").id
        self.mocap = int(model.body("mocap_target").mocapid[0])
        self.lo, self.hi = model.actuator_ctrlrange.T.copy()


def make(max_steps: int = MAX_STEPS, budget=None):
    import jax
    import jax.numpy as jnp

    from limen.task import Budget, EnvStep, Task

    mujoco, mjx = mj.require_mujoco()
    model = load_model()
    ix = _Model(model)
    mjx_model = mjx.put_model(model, impl="jax")
    d0 = mujoco.MjData(model)
    d0.qpos[:], d0.ctrl[:] = ix.home, ix.home_ctrl
    mujoco.mj_forward(model, d0)
    template = jax.tree.map(jnp.asarray, mjx.put_data(model, d0, impl="jax"))
    lo, hi = jnp.asarray(ix.lo, jnp.float32), jnp.asarray(ix.hi, jnp.float32)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731

    def info_for(d, params, step_count, prev_ctrl, cum, n):
        t = step_count * CTRL_DT
        pos, vel = target(t, params, jnp)
        grip = d.site_xpos[ix.gripper]
        dist = jnp.linalg.norm(grip - pos)
        return {"target_pos": pos, "target_vel": vel, "gripper_pos": grip,
                "gripper_target_dist": dist, "step_count": f32(step_count), "time": f32(t),
                "prev_ctrl": prev_ctrl, "traj_params": params,
                "cumulative_tracking_error": f32(cum), "tracking_steps": f32(n)}, dist

    def reset(key):
        ks = jax.random.split(key, 5)
        bounds = (FREQ_XY, FREQ_XY, FREQ_Z, PHASE, PHASE)
        params = {name: jax.random.uniform(k, (), minval=a, maxval=b)
                  for name, k, (a, b) in zip(TRAJ_KEYS, ks, bounds)}
        pos, _ = target(0.0, params, jnp)
        d = template.replace(mocap_pos=template.mocap_pos.at[ix.mocap].set(pos))
        info, _ = info_for(d, params, 0.0, template.ctrl, 0.0, 0.0)
        return mj.State(mj.data_view(d), info, {"data": d})

    def step(key, state, action):
        del key
        action = jnp.clip(action, -1.0, 1.0)
        d = state.sim["data"]
        prev = d.ctrl
        d = d.replace(ctrl=jnp.clip(prev + ACTION_SCALE * action, lo, hi))
        d = jax.lax.fori_loop(0, N_SUBSTEPS, lambda _, x: mjx.step(mjx_model, x), d)
        step_count = state.info["step_count"] + 1.0
        pos, _ = target(step_count * CTRL_DT, state.info["traj_params"], jnp)
        d = d.replace(mocap_pos=d.mocap_pos.at[ix.mocap].set(pos))
        info, dist = info_for(d, state.info["traj_params"], step_count, prev,
                              state.info["cumulative_tracking_error"], 0.0)
        info["cumulative_tracking_error"] = info["cumulative_tracking_error"] + dist
        info["tracking_steps"] = state.info["tracking_steps"] + 1.0
        bad = jnp.any(jnp.isnan(d.qpos)) | jnp.any(jnp.isnan(d.qvel))
        done = bad | (step_count >= max_steps)
        nxt = mj.State(mj.data_view(d), info, {"data": d})
        return EnvStep(nxt, done, bad, jnp.stack([jnp.where(bad, 1.0, dist)]))

    def success(metric_sum, length, last):
        return (length >= max_steps) & (metric_sum[0] / length < SUCCESS_DIST)

    def step_success(metric_sum, length, last):  # the reference's per-step "success" metric
        return metric_sum[0] / length < SUCCESS_DIST

    def score_raw(raw: dict) -> dict:
        """Success from a recorded trajectory: ``raw[k]`` is (T+1, ...), states 0..T."""
        dist = np.asarray(raw["gripper_target_dist"])[1:]
        steps = len(dist)
        finite = bool(np.all(np.isfinite(np.asarray(raw["qpos"]))))
        mean = float(dist.mean()) if steps else float("inf")
        return {"success": bool(finite and steps >= max_steps and mean < SUCCESS_DIST),
                "mean_dist": mean, "steps": steps}

    def native():
        return NativePanda(load_model(), max_steps)

    constants = {"CTRL_DT": CTRL_DT, "ACTION_SCALE": ACTION_SCALE, "MAX_STEPS": max_steps,
                 "TARGET_SPEED": TARGET_SPEED, "TARGET_RADIUS": TARGET_RADIUS,
                 "TARGET_CENTER": jnp.asarray(TARGET_CENTER, jnp.float32),
                 "SUCCESS_DIST": SUCCESS_DIST}
    return Task(
        name=TASK_NAME,
        description=("Panda arm: keep the gripper on a moving 3-D Lissajous target for 500 "
                     "steps; success = mean tracking error < 2 cm."),
        state_doc=STATE_DOC,
        default_observation=DEFAULT_OBSERVATION,
        default_reward=DEFAULT_REWARD,
        reset=reset,
        step=step,
        success=success,
        num_actions=None,
        action_dim=int(model.nu),
        max_steps=max_steps,
        # Reference (configs/panda_pick_and_track.yaml): 2048 envs, cascade 5 M, full 15 M,
        # 3 seeds, no cascade cut; unroll 10, 32 minibatches, 8 epochs.
        budget=budget or Budget(cascade_steps=5_000_000, full_steps=15_000_000,
                                cascade_threshold=0.0, seeds=3, num_envs=2048, num_steps=10,
                                eval_episodes=64, chunks=10),
        metric_size=1,
        constants=constants,
        family="mujoco",
        offline=offline_hints(ix.lo[:7], ix.hi[:7]),
        simulator=(model, mjx_model),
        ppo={"lr": 5e-4, "gamma": 0.97, "gae_lambda": 0.95, "ent_coef": 0.015,
             "max_grad_norm": 1.0, "update_epochs": 8, "num_minibatches": 32,
             "hidden": (32, 32, 32, 32), "critic_hidden": (256, 256, 256, 256, 256),
             "activation": "swish", "anneal_lr": False},
        # configs/panda_pick_and_track.yaml lines 14-43 (training)
        presets={"paper": mj.brax_paper_preset(
            lr=5e-4, ent_coef=0.015, max_grad_norm=1.0, num_envs=2048, unroll=10,
            batch_size=1024, num_minibatches=32, epochs=8, policy=(32, 32, 32, 32),
            value=(256, 256, 256, 256, 256), num_evals=20)},
        step_success=step_success,
        # mean tracking error, m: the eval_error curve, which moves before success does
        episode_error=lambda metric_sum, length: metric_sum[0] / length,
        raw_fields=RAW_FIELDS,
        state_from_raw=lambda raw: mj.state_from_raw(raw, NESTED),
        raw_from_state=lambda state: mj.flatten_raw(state, NESTED),
        success_from_raw=lambda raw: score_raw(raw)["success"],
        score_raw=score_raw,
        native=native,
    )


class NativePanda(mj.NativeSim):
    """panda-track in plain MuJoCo: same trajectory, same control, float64."""

    def __init__(self, model, max_steps: int = MAX_STEPS):
        super().__init__(model, max_steps)
        self.ix = _Model(model)

    def reset(self, state) -> dict:
        self.load(state)
        self.params = {k: float(v) for k, v in state.info["traj_params"].items()}
        self.info = mj.flatten_raw(state, NESTED)
        for k in mj.Data._fields:
            self.info.pop(k)
        return self.raw()

    def step(self, action) -> tuple[dict, bool]:
        action = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        prev = self.data.ctrl.copy()
        self.substeps(np.clip(prev + ACTION_SCALE * action, self.ix.lo, self.ix.hi), N_SUBSTEPS)
        step_count = float(self.info["step_count"]) + 1.0
        t = step_count * CTRL_DT
        pos, vel = target(t, self.params, np)
        self.data.mocap_pos[self.ix.mocap] = pos
        grip = self.data.site_xpos[self.ix.gripper].copy()
        dist = float(np.linalg.norm(grip - pos))
        self.info = {
            "target_pos": pos, "target_vel": vel, "gripper_pos": grip,
            "gripper_target_dist": np.float64(dist), "step_count": np.float64(step_count),
            "time": np.float64(t), "prev_ctrl": prev, "traj_params": self.info["traj_params"],
            "cumulative_tracking_error": np.float64(self.info["cumulative_tracking_error"] + dist),
            "tracking_steps": np.float64(self.info["tracking_steps"] + 1.0)}
        bad = not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))
        return self.raw(), bool(bad or step_count >= self.max_steps)


def __getattr__(name):
    if name == "TASK":
        global TASK
        TASK = make()
        return TASK
    raise AttributeError(name)
