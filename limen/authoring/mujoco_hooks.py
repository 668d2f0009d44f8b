"""A MuJoCo task's own part of a control step, written once for both simulators.

Every hook takes ``xp``, numpy or jax.numpy: MJX runs them on float32 JAX arrays
inside ``jit``, the native twin (:mod:`limen.authoring.mujoco_native`) on float64
NumPy arrays, so the two simulators step the same task. Hooks read ``d`` (an MjData
or mjx.Data) and ``prev``, the step's starting :class:`State` (``prev.sim`` holds the
episode's pre-drawn randomness); they return values and never write the simulator:
a hook that moves something returns *edits*, ``{field: (row, value)}``, which the
simulator writes into ``d.<field>[row, :len(value)]`` (``xfrc_applied``, ``mocap_pos``).

One step, in order::

    count = prev.info["step_count"] + 1
    edits, now = forces(count, prev, xp)           # applied during the physics
    ctrl = control(action, prev, xp)               # action clipped to [-1, 1]
    ... the physics substeps ...
    edits, later = targets(count, prev, xp)        # placed after it (and at reset)
    info = prev.info | now | later | sensors | readings(d, now | later, xp)
    info |= carry(prev, info, action, xp)
    failed = NaN or inf in qpos/qvel | failed(info, xp)
    metric(info, failed, xp)                       # MJX only: summed for success

Reset (MJX only; the twin starts from the JAX reset state): ``randomise`` on the keyframe's
data, ``targets`` at count 0, the sensors and readings; every other info entry is zero.
"""

from __future__ import annotations

from .mujoco_state import State, sensor_slices


class Hooks:
    """Subclass and override what the task needs; ``__init__`` reads the model's indices.
    Each sensor named in ``sensors`` becomes an info entry of its own name."""

    sensors: tuple[str, ...] = ()

    def __init__(self, model):
        self.model = model
        self.sensor_slices = sensor_slices(model, self.sensors)

    def dynamics(self, key, model) -> dict:
        """Robot mode's dynamics randomisation: mjx.Model fields -> this episode's values
        (JAX), drawn at reset from ``model`` (the nominal mjx.Model). None of it in sim
        mode, nor in the native twin (which transfers to nominal dynamics)."""
        return {}

    def randomise(self, key, d) -> tuple:
        """An episode's randomness, drawn at reset with JAX from the start's mjx.Data:
        (that data, edited where the start is random; sim entries such as a push plan;
        info entries such as trajectory parameters)."""
        return d, {}, {}

    def control(self, action, prev: State, xp):
        """The actuator targets for a clipped action."""
        raise NotImplementedError

    def forces(self, count, prev: State, xp) -> tuple[dict, dict]:
        """What acts on the robot during step ``count``: (edits, info entries)."""
        return {}, {}

    def targets(self, count, prev: State, xp) -> tuple[dict, dict]:
        """The scene's moving targets at step ``count``, placed after the physics (and at
        reset with ``count`` 0): (edits, info entries)."""
        return {}, {}

    def readings(self, d, now: dict, xp) -> dict:
        """Info entries read from the simulator after the step (``now``: this step's
        entries from ``forces`` and ``targets``)."""
        return {}

    def carry(self, prev: State, info: dict, action, xp) -> dict:
        """Info entries that run on from the last step (sums, the last action)."""
        return {}

    def failed(self, info: dict, xp):
        """Whether the episode ends in failure now (a fall); NaN ends it anyway."""
        return False

    def metric(self, info: dict, failed, xp):
        """This step's metric vector, summed over the episode for the success rule."""
        raise NotImplementedError


def diverged(d, xp):
    """The simulation blew up: a NaN or inf in the state."""
    return ~(xp.all(xp.isfinite(d.qpos)) & xp.all(xp.isfinite(d.qvel)))


def next_info(hooks: Hooks, prev: State, d, now: dict, action, xp) -> dict:
    """The step's info from its start, the hooks' entries and the simulator after it;
    entries no hook recomputes keep their value."""
    info = {**prev.info, **now, **all_readings(hooks, d, now, xp)}
    return {**info, **hooks.carry(prev, info, action, xp)}


def all_readings(hooks: Hooks, d, now: dict, xp) -> dict:
    """The named sensors' values, then the task's own readings."""
    sensors = {name: d.sensordata[where] for name, where in hooks.sensor_slices.items()}
    return {**sensors, **hooks.readings(d, now, xp)}
