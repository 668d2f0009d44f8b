"""The task files ``limen new-task`` writes: commented starting points that pass
``limen check-task`` as written. Each is a format string over ``{name}`` (the task's
name) and, for MuJoCo, ``{model}`` (the scene file's path, or None for the inline example).
"""

GRIDWORLD = '''\
"""{name}: pick up the red ball in one 9x9 room; a blue pyramid is a distractor.

Written by `limen new-task`; change what the task is and keep the shape. Check it before
a run, then evolve it (docs/tasks.md, "Your own task", walks through every part):

    limen check-task THIS_FILE
    limen evolve --task THIS_FILE --iterations 10 --out runs/{name}
"""

from xminigrid.core.goals import AgentHoldGoal

from limen.authoring.gridworld import tile, xland_task
from limen.core.task import Budget

TASK = xland_task(
    name="{name}",
    # One line; the LLM reads it, and `limen tasks` shows it.
    description="Pick up the red ball in a 9x9 room within 80 steps. A blue pyramid is a distractor.",
    # Any XLand-MiniGrid environment id: R1 is one room, R4 four rooms (xminigrid's registry).
    env_id="XLand-MiniGrid-R1-9x9",
    # The success metric is the goal met, never the evolved reward. Goals and rules are
    # xminigrid's (xminigrid.core.goals, xminigrid.core.rules): a rule such as
    # AdjacentRule turns two objects put side by side into a third.
    goal=AgentHoldGoal(tile=tile("BALL", "RED")),
    rules=[],
    init_tiles=[tile("BALL", "RED"), tile("PYRAMID", "BLUE")],
    max_steps=80,
    # Environment steps per seed. The cascade stops a candidate whose success at
    # cascade_steps is under the threshold; measure where that gate belongs with
    # bench/cascade_gate.py on a run with the gate lifted.
    budget=Budget(cascade_steps=500_000, full_steps=1_000_000, cascade_threshold=0.05),
    # Hints for the offline mutator's gridworld genes: the object to pick up, the one to
    # carry, where to bring it (None: holding it is the goal), the goal's kind, and the
    # other objects. A goal with stages lists them ("stages": see tasks/gridworld_chain.py).
    offline={{"pick": ("BALL", "RED"), "carry": ("BALL", "RED"), "target": None,
             "goal": "hold", "others": [("PYRAMID", "BLUE")]}},
)
'''

MUJOCO = '''\
"""{name}: bring the joints to a target pose drawn at each reset, and hold it there.

Written by `limen new-task` for {model_doc}. The hooks below are a
generic starting point for a model of hinge and slide joints: the target is a random
pose inside the joints' ranges; success is being within SUCCESS_DIST of it (joint space)
for the last HOLD_STEPS steps. Make them your task's: what the robot must do (the
readings and the metric), how an action becomes ctrl, what is random at reset. Then:

    limen check-task THIS_FILE
    limen evolve --task THIS_FILE --iterations 10 --out runs/{name}
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from limen.authoring import mujoco as mj
from limen.core.task import Budget

TASK_NAME = "{name}"
MODEL = {model}  # the scene file; None: the inline example below
CTRL_DT, SIM_DT = 0.02, 0.01  # one action per CTRL_DT, simulated in steps of SIM_DT
MAX_STEPS = 100
SUCCESS_DIST, HOLD_STEPS = 0.05, 10

# The inline example: a puck on a table, pushed by two motors along x and y.
EXAMPLE_XML = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="puck">
      <joint name="x" type="slide" axis="1 0 0" range="-0.3 0.3" damping="1"/>
      <joint name="y" type="slide" axis="0 1 0" range="-0.3 0.3" damping="1"/>
      <geom type="sphere" size="0.02" mass="0.1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="1" ctrlrange="-1 1"/>
    <motor joint="y" gear="1" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""


def load_model():
    mujoco, _ = mj.require_mujoco()
    if MODEL is None:
        return mujoco.MjModel.from_xml_string(EXAMPLE_XML)
    return mujoco.MjModel.from_xml_path(str(Path(MODEL)))  # assets relative to the file


class Reach(mj.Hooks):
    """The task's own part of a step; each hook runs on numpy and jax.numpy alike (xp),
    so the native MuJoCo twin steps the same task as MJX."""

    def __init__(self, model):
        super().__init__(model)
        if model.nq != model.nv:
            raise ValueError("this template reaches joint poses of hinge and slide joints; "
                             "a free or ball joint needs readings of your own")
        self.q_lo, self.q_hi = joint_ranges(model)
        lo, hi = model.actuator_ctrlrange.T.copy()
        free = hi <= lo  # actuators without a control range: [-1, 1]
        self.c_lo, self.c_hi = np.where(free, -1.0, lo), np.where(free, 1.0, hi)

    def randomise(self, key, d):  # what is random in an episode, drawn at reset
        target = jax.random.uniform(key, self.q_lo.shape, minval=self.q_lo, maxval=self.q_hi)
        return d, {{}}, {{"target_qpos": target}}

    def control(self, action, prev, xp):  # an action in [-1, 1] -> ctrl in its range
        return self.c_lo + 0.5 * (action + 1.0) * (self.c_hi - self.c_lo)

    def readings(self, d, now, xp):  # state.info entries read from the simulator
        return {{"joint_pos": d.qpos}}

    def carry(self, prev, info, action, xp):  # entries that depend on the last step
        error = info["target_qpos"] - info["joint_pos"]
        dist = xp.sqrt(xp.sum(error * error))
        inside = xp.where(dist < SUCCESS_DIST, prev.info["inside_steps"] + 1.0, 0.0)
        return {{"error": error, "dist": dist, "inside_steps": inside}}

    def metric(self, info, failed, xp):  # summed over an episode for the success rule
        return xp.stack([xp.where(failed, 1.0, info["dist"]), info["inside_steps"]])


def joint_ranges(model):
    """Each qpos entry's range: the joint's, or [-1, 1] where it has none."""
    lo, hi = -np.ones(model.nq), np.ones(model.nq)
    for j in range(model.njnt):
        if model.jnt_limited[j]:
            adr = model.jnt_qposadr[j]
            lo[adr], hi[adr] = model.jnt_range[j]
    return lo, hi


def state_doc(nq, nu) -> str:
    # Every field φ and R may read, for the LLM: name, shape, meaning, units.
    return mj.doc_head("{name}") + f"""\\
| `state.data.qpos` | ({{nq}},) | joint positions (rad or m) |
| `state.data.qvel` | ({{nq}},) | joint velocities |
| `state.data.ctrl` | ({{nu}},) | the actuator commands now applied |
| `state.data.actuator_force` | ({{nu}},) | actuator forces |
| `state.info["target_qpos"]` | ({{nq}},) | the pose to reach, fixed for the episode |
| `state.info["joint_pos"]` | ({{nq}},) | qpos after the step |
| `state.info["error"]` | ({{nq}},) | target_qpos - joint_pos |
| `state.info["dist"]` | () | its length |
| `state.info["inside_steps"]` | () | consecutive steps up to now with dist < SUCCESS_DIST |
| `state.info["step_count"]` | () | control steps taken (episode: MAX_STEPS) |
Actions: {{nu}} values in [-1, 1] (clipped), scaled to each actuator's control range.
Constants defined for you: CTRL_DT, MAX_STEPS, SUCCESS_DIST, HOLD_STEPS.
Success: dist < SUCCESS_DIST on each of the episode's last HOLD_STEPS steps.
"""


DEFAULT_OBSERVATION = \'\'\'\\
import jax.numpy as jnp


def get_observation(state):
    return jnp.concatenate([state.data.qpos, state.data.qvel, state.info["target_qpos"]])
\'\'\'

DEFAULT_REWARD = \'\'\'\\
import jax.numpy as jnp


def compute_reward(state, action, next_state):
    return jnp.where(next_state.info["dist"] < SUCCESS_DIST, 1.0, 0.0)
\'\'\'


# Robot mode (--observe robot): φ reads only what the robot senses, as state.sensors;
# the reward and the success rule still read everything. Each sensor: its shape, how the
# simulator computes its true value (a hook, on numpy or jax.numpy alike), its noise (a
# std, drawn per step; limen/core/sensors.py: a bias per episode, a drift).
def sensors(nq, nu) -> dict:
    return {{
        "joint_pos": mj.Sensor((nq,), lambda s, xp: s.data.qpos, noise=0.001,
                               doc="joint encoders (rad or m)"),
        "joint_vel": mj.Sensor((nq,), lambda s, xp: s.data.qvel, noise=0.01,
                               doc="their velocities"),
        "target": mj.Sensor((nq,), lambda s, xp: s.info["target_qpos"],
                            doc="the commanded pose (exact: we send it)"),
        # no message carries this one: the robot-side node knows what it sent, so it has
        # the action's shape
        "last_act": mj.Sensor((nu,), lambda s, xp: s.data.ctrl, doc="the commands sent"),
    }}


# How the robot's driver publishes those sensors: message -> (ROS type, {{field: sensor}}),
# one message field to one sensor (limen/rosio/sensor_msgs.py lists the types and fields).
SENSOR_MESSAGES = {{
    "joint_states": ("sensor_msgs/JointState", {{"position": "joint_pos", "velocity": "joint_vel"}}),
    "target_joint_states": ("sensor_msgs/JointState", {{"position": "target"}}),
}}

# Robot mode's default φ: over the sensors only.
ROBOT_OBSERVATION = \'\'\'\\
import jax.numpy as jnp


def get_observation(state):
    s = state.sensors
    return jnp.concatenate([s["joint_pos"], s["joint_vel"], s["target"]])
\'\'\'


def robot_hints(nq) -> dict:
    """The offline mutator's features over the sensors (besides each sensor as it reads),
    its robot-mode default genome, and how each sim-mode feature reads on the robot
    (``--seed-from`` a sim-mode run carries its genomes over by this table; None: no
    sensor gives it)."""
    err = '(state.sensors["target"] - state.sensors["joint_pos"])'
    return {{
        "robot_features": {{"error": (nq, err),
                            "dist": (1, f"jnp.linalg.norm({{err}}) / SUCCESS_DIST")}},
        "robot_default": ["joint_pos", "joint_vel", "target"],
        "robot_port": {{"joint_pos": "joint_pos", "joint_vel": "joint_vel", "target": "target",
                       "error": "error", "dist": "dist", "hold": None,
                       "last_action": "last_act", "time": None}},
    }}


def offline_hints(nq, nu) -> dict:
    """What the offline mutator may combine: features (size, expression over `state`)
    and reward terms (starting weight, expression, or a potential over `s`). `default`
    is the genome of the default φ and R; check-task checks that it matches them."""
    i, n = 'state.info', 'next_state.info'
    return {{
        "features": {{
            "joint_pos": (nq, "state.data.qpos"),
            "joint_vel": (nq, "state.data.qvel"),
            "target": (nq, f'{{i}}["target_qpos"]'),
            "error": (nq, f'{{i}}["error"]'),
            "dist": (1, f'{{i}}["dist"] / SUCCESS_DIST'),
            "hold": (1, f'{{i}}["inside_steps"] / HOLD_STEPS'),
            "last_action": (nu, "state.data.ctrl"),
            "time": (1, f'{{i}}["step_count"] / MAX_STEPS'),
        }},
        "terms": {{
            "success": (1.0, f'jnp.where({{n}}["dist"] < SUCCESS_DIST, 1.0, 0.0)'),
            "neg_dist": (1.0, f'-{{n}}["dist"]'),
            "near": (1.0, f'jnp.exp(-jnp.square({{n}}["dist"] / SUCCESS_DIST))'),
            "approach": (10.0, {{"potential": '-s.info["dist"]'}}),
            "action": (0.01, "-jnp.sum(jnp.square(jnp.clip(action, -1.0, 1.0)))"),
            "joint_vel": (0.01, "-jnp.sum(jnp.square(next_state.data.qvel))"),
        }},
        "default": {{"obs": ["joint_pos", "joint_vel", "target"], "reward": {{"success": 1.0}}}},
        **robot_hints(nq),
    }}


def success_states(reset):
    """States from which the task succeeds within one step, and that step's action: the
    joints at the target, at rest, and a zero action. ``limen check-task`` steps them and
    checks that success then holds, and runs every reward term there (random actions
    from reset may never get near it)."""
    def build(key):
        s = reset(key)
        at_rest = mj.with_data(s, qpos=s.info["target_qpos"], qvel=jnp.zeros_like(s.data.qvel))
        return at_rest, jnp.zeros(s.data.ctrl.shape, jnp.float32)
    return build


def make(max_steps: int = MAX_STEPS):
    model = load_model()
    nq, nu = int(model.nq), int(model.nu)
    task = mj.mujoco_task(
        Reach(model), name=TASK_NAME, ctrl_dt=CTRL_DT, sim_dt=SIM_DT, max_steps=max_steps,
        keyframe=None, description="Reach a random joint pose and hold it (limen new-task).",
        state_doc=state_doc(nq, nu), default_observation=DEFAULT_OBSERVATION,
        default_reward=DEFAULT_REWARD,
        # state.info's entries in a raw record (the data fields come first by themselves)
        raw_fields={{"target_qpos": (nq,), "joint_pos": (nq,), "error": (nq,), "dist": (),
                    "inside_steps": (), "step_count": ()}},
        offline=offline_hints(nq, nu), metric_size=2,
        sensors=sensors(nq, nu), robot_observation=ROBOT_OBSERVATION,
        sensor_messages=SENSOR_MESSAGES,
        step_success=lambda metric_sum, length, last: last[1] >= 1,  # on target now
        success=lambda metric_sum, length, last: (length >= max_steps) & (last[1] >= HOLD_STEPS),
        constants={{"SUCCESS_DIST": SUCCESS_DIST, "HOLD_STEPS": HOLD_STEPS}},
        budget=Budget(cascade_steps=200_000, full_steps=200_000, cascade_threshold=0.0,
                      seeds=3, num_envs=64, num_steps=16, eval_episodes=64, chunks=4),
        ppo={{"gamma": 0.99, "hidden": (64, 64), "lr": 3e-3, "update_epochs": 4,
             "num_minibatches": 4}},
    )
    return dataclasses.replace(task, success_states=success_states(task.reset))


__getattr__ = mj.lazy_task(make)  # TASK is built on first use: listing tasks loads no model
'''
