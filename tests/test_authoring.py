"""The task-authoring API (``limen.authoring.mujoco``) on a toy task built from inline MJCF:
reset, step, NaN and failure endings, the raw record both ways, the native twin against
MJX, recorded-trajectory scoring and the lazy ``TASK``. The shipped tasks on the same
builder are covered by tests/test_mujoco.py. One MJX compile per module (seconds here:
the model is a single slider)."""

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from limen.authoring import mujoco as mj  # noqa: E402
from limen.core.task import Budget  # noqa: E402

# A cart on a rail: one slide joint, one motor, a velocity sensor.
CART_XML = """
<mujoco>
  <worldbody>
    <body name="cart">
      <joint name="slide" type="slide" axis="1 0 0" damping="0.5"/>
      <geom type="box" size="0.05 0.05 0.05" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor joint="slide" gear="2" ctrlrange="-1 1"/></actuator>
  <sensor><jointvel name="speed" joint="slide"/></sensor>
  <keyframe><key name="home" qpos="0" ctrl="0"/></keyframe>
</mujoco>
"""
RAIL_END = 1.0  # the cart falls off beyond it
INFO_FIELDS = {"speed": (1,), "goal": (), "push": (), "pos": (), "error": (),
               "step_count": ((), "int32")}
RAW_FIELDS = {"qpos": (1,), "qvel": (1,), "ctrl": (1,), "actuator_force": (1,), **INFO_FIELDS}


class Cart(mj.Hooks):
    """Drive the cart to a goal drawn at reset; a shove on every fourth step."""

    sensors = ("speed",)

    def __init__(self, model):
        super().__init__(model)
        self.cart = model.body("cart").id

    def randomise(self, key, d):
        return d, {}, {"goal": jax.random.uniform(key, (), minval=0.2, maxval=0.5)}

    def control(self, action, prev, xp):
        return action

    def forces(self, count, prev, xp):
        push = xp.where(count % 4 == 1, 1.5, 0.0)
        return {"xfrc_applied": (self.cart, xp.stack([push]))}, {"push": push}

    def readings(self, d, now, xp):
        return {"pos": d.qpos[0]}

    def carry(self, prev, info, action, xp):
        return {"error": xp.abs(info["pos"] - info["goal"])}

    def failed(self, info, xp):
        return xp.abs(info["pos"]) > RAIL_END

    def metric(self, info, failed, xp):
        return xp.stack([info["error"]])


def make(max_steps=30):
    mujoco = mj.require_mujoco()[0]
    return mj.mujoco_task(
        Cart(mujoco.MjModel.from_xml_string(CART_XML)), name="cart", description="toy",
        state_doc="## the cart\n", default_observation="", default_reward="",
        ctrl_dt=0.02, sim_dt=0.005, max_steps=max_steps, raw_fields=INFO_FIELDS,
        step_success=lambda metric_sum, length, last: metric_sum[0] / length < 0.05,
        episode_error=lambda metric_sum, length: metric_sum[0] / length,
        error_name="mean_error", budget=Budget(100, 100, 0.0))


@pytest.fixture(scope="module")
def cart():
    return make()


@pytest.fixture(scope="module")
def episode(cart):
    """20 MJX steps of fixed random actions from one reset, with their raw records."""
    step = jax.jit(cart.step)
    state = jax.jit(cart.reset)(jax.random.key(1))
    actions = np.random.default_rng(0).uniform(-1.2, 1.2, (20, 1)).astype(np.float32)
    states, outs = [state], []
    for a in actions:
        outs.append(step(None, states[-1], jnp.asarray(a)))
        states.append(outs[-1].state)
    return step, states, outs, actions


def test_reset_fills_every_raw_field_in_order(cart):
    s = cart.reset(jax.random.key(1))
    assert list(s.info) == [k for k in RAW_FIELDS if k not in mj.Data._fields]
    assert s.info["step_count"].dtype == jnp.int32 and int(s.info["step_count"]) == 0
    assert 0.2 <= float(s.info["goal"]) <= 0.5 and float(s.info["pos"]) == 0.0
    assert cart.state_doc.startswith("## the cart\n") and cart.state_doc.endswith(mj.DOC_END)
    assert cart.raw_fields == RAW_FIELDS and cart.action_dim == 1 and cart.family == "mujoco"
    assert cart.simulator[0].opt.timestep == 0.005 and cart.constants["MAX_STEPS"] == 30


def test_step_counts_pushes_and_carries(episode):
    _, states, outs, actions = episode
    assert [int(s.info["step_count"]) for s in states[:4]] == [0, 1, 2, 3]
    assert [float(s.info["push"]) for s in states[1:6]] == [1.5, 0.0, 0.0, 0.0, 1.5]
    np.testing.assert_allclose(states[3].data.ctrl, np.clip(actions[2], -1, 1))
    s = states[-1]
    error = abs(float(s.info["pos"]) - float(s.info["goal"]))
    assert float(s.info["error"]) == pytest.approx(error)
    # the named sensor, read as MuJoCo computes it: at the start of the last substep
    np.testing.assert_allclose(s.info["speed"], s.data.qvel, atol=1e-2)
    assert float(s.info["speed"][0]) != float(states[-2].info["speed"][0])
    assert not any(bool(o.done) for o in outs) and outs[-1].metric.shape == (1,)


def test_nan_and_failure_end_the_episode(cart, episode):
    step, states, _, _ = episode
    s = states[5]
    blown = s._replace(sim={**s.sim, "data": s.sim["data"].replace(qvel=jnp.full(1, jnp.nan))})
    out = step(None, blown, jnp.zeros(1))
    assert bool(out.done) and bool(out.terminated)
    off = s._replace(sim={**s.sim, "data": s.sim["data"].replace(qpos=jnp.full(1, 1.5))})
    out = step(None, off, jnp.zeros(1))
    assert bool(out.done) and bool(out.terminated)
    final = states[-1]._replace(info={**states[-1].info, "step_count": jnp.int32(29)})
    last = step(None, final, jnp.zeros(1))
    assert bool(last.done) and not bool(last.terminated)  # the time limit is no failure


def test_raw_record_round_trip(cart, episode):
    _, states, _, _ = episode
    raw = cart.raw_from_state(states[7])
    assert set(raw) == set(RAW_FIELDS)  # in the state's order: a jitted one comes back sorted
    back = cart.state_from_raw(raw)
    for k in RAW_FIELDS:
        got = getattr(back.data, k) if k in mj.Data._fields else back.info[k]
        np.testing.assert_array_equal(got, raw[k])


def test_native_twin_matches_mjx(cart, episode):
    _, states, _, actions = episode
    twin = cart.native()
    records, dones = [twin.reset(states[0])], []
    for a in actions:
        raw, done = twin.step(a)
        records.append(raw)
        dones.append(done)
    assert not any(dones) and list(records[-1]) == list(RAW_FIELDS)
    for k in RAW_FIELDS:  # float32 MJX against float64 MuJoCo, no contacts: close
        mjx_k = np.stack([cart.raw_from_state(s)[k] for s in states])
        np.testing.assert_allclose(np.stack([r[k] for r in records]), mjx_k, atol=2e-5, err_msg=k)
    assert records[-1]["step_count"].dtype == np.int32 and records[-1]["pos"].dtype == np.float64


def test_a_recorded_trajectory_is_scored_as_an_episode(cart, episode):
    _, states, outs, _ = episode
    raw = {k: np.stack([cart.raw_from_state(s)[k] for s in states]) for k in RAW_FIELDS}
    score = cart.score_raw(raw)
    mean = float(np.mean([float(o.metric[0]) for o in outs]))
    assert score["steps"] == 20 and not score["survived"] and not score["success"]
    assert score["mean_error"] == pytest.approx(mean, rel=1e-5)
    assert cart.success_from_raw(raw) is False
    # `limen score` hands the T actions along with the T+1 states: they are not read
    actions = np.zeros((len(states) - 1, 1))
    assert cart.score_raw({**raw, "action": actions}) == score
    raw["pos"][4] = 1.5  # off the rail at step 4: the episode is over there
    assert cart.score_raw(raw)["steps"] == 4


def test_lazy_task_builds_once():
    calls = []
    getter = mj.lazy_task(lambda: calls.append(1) or "task")
    assert getter("TASK") == "task" and getter("TASK") == "task" and calls == [1]
    with pytest.raises(AttributeError):
        getter("OTHER")


def test_builder_refuses_mismatched_steps_and_fields():
    with pytest.raises(ValueError, match="whole number"):
        mj.substeps(0.02, 0.003)
    mujoco = mj.require_mujoco()[0]
    hooks = Cart(mujoco.MjModel.from_xml_string(CART_XML))
    with pytest.raises(ValueError, match="qpos"):
        mj.mujoco_task(hooks, name="x", description="", state_doc="", ctrl_dt=0.02,
                       sim_dt=0.01, max_steps=5, raw_fields={"qpos": (2,), **INFO_FIELDS},
                       step_success=None, episode_error=None, default_observation="",
                       default_reward="", budget=None)


def test_an_info_entry_missing_from_raw_fields_is_named():
    class Stray(Cart):
        def readings(self, d, now, xp):
            return {"pos": d.qpos[0], "oops": d.qpos[0]}

    mujoco = mj.require_mujoco()[0]
    task = mj.mujoco_task(
        Stray(mujoco.MjModel.from_xml_string(CART_XML)), name="x", description="",
        state_doc="", default_observation="", default_reward="", ctrl_dt=0.02, sim_dt=0.01,
        max_steps=5, raw_fields=INFO_FIELDS, step_success=None, budget=None)
    with pytest.raises(ValueError, match="oops"):
        task.reset(jax.random.key(0))


def test_mjx_loads_without_warp_and_prints_nothing_unless_asked():
    """LIMEN's tasks run MJX's JAX backend: a process that imports MJX through
    require_mujoco skips NVIDIA Warp (seconds of import) unless LIMEN_MJX_WARP=1."""
    import importlib.util
    import os
    import subprocess
    import sys

    probe = ("import sys\nfrom limen.authoring.mujoco_assets import require_mujoco\n"
             "require_mujoco()\nprint('warp' in sys.modules)\n")
    env = {k: v for k, v in os.environ.items() if k != "LIMEN_MJX_WARP"}
    r = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0 and r.stdout == "False\n", r.stdout + r.stderr  # no notice either
    if importlib.util.find_spec("warp") is None:
        return  # the warp half needs warp-lang (installed with playground)
    r = subprocess.run([sys.executable, "-c", probe], env={**env, "LIMEN_MJX_WARP": "1"},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "True", r.stdout + r.stderr
