"""The MuJoCo tasks on the CPU: env, interfaces on real states, a tiny training run,
policy export, and the native MuJoCo rollout against MJX.

MJX compiles slowly on the CPU (tens of seconds per step graph), so each task's
step is compiled once per module and shared; episodes are shortened where the test
allows. Skipped when the ``mujoco`` extra is not installed.
"""

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from limen.rosio.bags import task_raw_fields  # noqa: E402
from limen.training.evaluate import evaluate_interface  # noqa: E402
from limen.training.policy import load_policy, save_policy  # noqa: E402
from limen.training.mlp import init_policy  # noqa: E402
from limen.safety.program import Interface, Rejected, run_checks, trace_interface  # noqa: E402
from limen.jobs.rollout import interface_functions, rollout  # noqa: E402
from limen_tasks import go1_push, panda_track  # noqa: E402

# An interface in the paper's style: info readings, raw data fields, task constants.
PAPER_STYLE_GO1 = '''\
import jax
import jax.numpy as jnp

SCALE = 5.0


def _tilt(state):
    return jnp.linalg.norm(state.info["gravity"][:2])


def get_observation(state):
    info = state.info
    return jnp.concatenate([
        info["gravity"], info["gyro"] / SCALE, info["local_linvel"], info["upvector"],
        info["pos_xy"], jnp.stack([jnp.sin(info["heading"]), jnp.cos(info["heading"]),
                                   info["height"] - STANDING_HEIGHT, _tilt(state)]),
        info["push_force"] / 400.0, jnp.reshape(jnp.linalg.norm(info["push_force"]), (1,)),
        state.data.qpos[7:] - DEFAULT_POSE, state.data.qvel[:6], state.data.actuator_force / 50.0,
        info["last_act"],
    ])


def compute_reward(state, action, next_state):
    dist = jnp.linalg.norm(next_state.info["pos_xy"])
    up = next_state.info["upvector"][-1]
    effort = jnp.sum(jnp.square(next_state.data.actuator_force))
    return 1.0 - jnp.tanh(5.0 * dist) + jnp.clip(up, 0.0, 1.0) - 1e-4 * effort
'''

PAPER_STYLE_PANDA = '''\
import jax.numpy as jnp


def get_observation(state):
    info = state.info
    p = info["traj_params"]
    t = info["step_count"].astype(jnp.float32) * CTRL_DT
    ahead = jnp.stack([TARGET_CENTER[0] + TARGET_RADIUS * jnp.sin(
        TARGET_SPEED * p["freq_x"] * (t + 0.2) + p["phase_x"]), p["freq_y"], p["freq_z"]])
    err = info["target_pos"] - info["gripper_pos"]
    return jnp.concatenate([state.data.qpos[:7], state.data.qvel[:7] / 2.0, err / 0.05,
                            info["target_vel"], ahead, info["prev_ctrl"][:7],
                            jnp.reshape(info["gripper_target_dist"], (1,))])


def compute_reward(state, action, next_state):
    return 1.0 - jnp.tanh(5.0 * next_state.info["gripper_target_dist"])
'''


def _random_policy(task, obs_dim, seed=0, gain=30.0):
    """A saved-and-loaded policy with random weights whose actions are far from 0."""
    params = init_policy(jax.random.key(seed), obs_dim, task.action_dim, (32, 32))
    params["actor"][-1]["w"] = params["actor"][-1]["w"] * gain
    return params


def _mjx_episode(task, step, interface, policy, steps, seed):
    """The same policy stepped with MJX, one jitted step at a time."""
    observe, _ = interface_functions(task, interface)
    state = jax.jit(task.reset)(jax.random.key(seed))
    raws, states, actions = [task.raw_from_state(state)], [state], []
    for _ in range(steps):
        a = policy.act(np.asarray(observe(state)))
        out = step(jax.random.key(0), state, jnp.asarray(a))
        state = out.state
        states.append(state)
        actions.append(a)
        raws.append(task.raw_from_state(state))
    return raws, states, actions


@pytest.fixture(scope="module")
def go1():
    # 40-step episodes keep the training and evaluation scans short on the CPU.
    return go1_push.make(max_steps=40)


@pytest.fixture(scope="module")
def go1_step(go1):
    return jax.jit(go1.step)


def test_push_schedule_and_plan(go1):
    plan = np.asarray(go1.reset(jax.random.key(3)).sim["plan"])
    size = np.linalg.norm(plan[:, :2], axis=1)
    assert plan.shape == (go1_push.N_PUSHES, 3)
    assert np.all((size >= 150) & (size <= 400)) and np.allclose(plan[:, 2], 0.1 * size)
    applied = [go1_push._push(t, plan, 0.0, np)[0] for t in range(1, 232)]
    on = [t for t, f in zip(range(1, 232), applied) if np.any(f)]
    assert on == [*range(75, 80), *range(150, 155), *range(225, 230)]
    assert np.allclose(applied[149], plan[1])  # step 150: the second push


def test_go1_reset_step_and_termination(go1, go1_step):
    s = go1.reset(jax.random.key(0))
    assert np.allclose(s.info["gravity"], [0, 0, -1], atol=1e-6)
    assert abs(float(s.info["height"]) - 0.278) < 1e-3
    for name, (shape, dtype) in task_raw_fields(go1).items():
        assert np.shape(go1.raw_from_state(s)[name]) == shape, name
        assert go1.raw_from_state(s)[name].dtype.kind == dtype.kind, name  # phi's wire type
    for _ in range(10):  # the home pose holds
        out = go1_step(jax.random.key(0), s, jnp.zeros(12))
        s = out.state
    assert not bool(out.done) and float(s.info["upvector"][2]) > 0.95
    assert int(s.info["step_count"]) == 10
    assert float(jnp.linalg.norm(s.info["pos_xy"])) < 0.05
    tipped = s._replace(sim={**s.sim, "data": s.sim["data"].replace(
        qpos=s.sim["data"].qpos.at[3:7].set(jnp.array([0.0, 1.0, 0.0, 0.0])))})
    out = go1_step(jax.random.key(0), tipped, jnp.zeros(12))
    assert bool(out.done) and bool(out.terminated)  # upside down ends the episode


@pytest.mark.parametrize("source", ["default", "paper"])
def test_go1_interfaces_on_real_states(go1, source):
    from limen.training.evaluate import _transitions
    iface = (Interface(go1.default_observation, go1.default_reward) if source == "default"
             else Interface.from_text(PAPER_STYLE_GO1))
    checked = trace_interface(iface, go1.constants, lambda: _transitions(go1))
    notes = run_checks(checked, *_transitions(go1))
    assert checked.obs_dim == (52 if source == "default" else 64) and notes == []


SIM_READER_OBS = PAPER_STYLE_GO1.replace(
    'info["last_act"],', 'info["last_act"], state.sim["plan"].reshape(-1),')
SIM_READER_REWARD = PAPER_STYLE_GO1.replace(
    'dist = jnp.linalg.norm(next_state.info["pos_xy"])',
    'dist = jnp.linalg.norm(next_state.sim["data"].qpos[:2])')


@pytest.mark.parametrize("source,what", [(SIM_READER_OBS, "get_observation"),
                                         (SIM_READER_REWARD, "compute_reward")])
def test_programs_reading_simulator_internals_are_rejected(go1, source, what):
    # state.sim is absent on the robot and in bag replays: such a program must not train.
    from limen.training.evaluate import _transitions
    with pytest.raises(Rejected) as e:
        trace_interface(Interface.from_text(source), go1.constants, lambda: _transitions(go1))
    assert e.value.message.startswith(what) and "state.sim[" in e.value.message
    assert "state.data and state.info" in e.value.message


def test_go1_training_export_and_native_rollout(go1, go1_step, tmp_path):
    budget = go1.budget._replace(num_envs=16, num_steps=8, full_steps=256, cascade_steps=128,
                                 chunks=2, seeds=2, eval_episodes=4, cascade_threshold=0.0)
    iface = Interface(go1.default_observation, go1.default_reward)
    r = evaluate_interface(go1, iface, budget, policy_dir=tmp_path / "pol")
    assert r.ok and r.stage == "full", r.error
    assert len(r.per_seed) == 2 and 0.0 <= r.fitness <= 1.0
    assert r.steps_per_seed == 256 and np.all(np.isfinite(r.curves[-1]["value_loss"]))
    drift = r.curves[-1]["eval_error"]  # mean distance from the origin per episode, m
    assert len(drift) == 2 and all(0.0 < d < 5.0 for d in drift), drift
    pol = load_policy(r.policy)
    assert pol.obs_dim == 52 and pol.action_dim == 12 and pol.obs_mean.shape == (52,)
    assert pol.obs_var.min() > 0 and not np.allclose(pol.obs_var, 1.0)  # statistics were learned
    traj = rollout(go1, Interface.from_text(pol.interface_source), pol, seed=1)
    assert traj.obs.shape == (40, 52) and traj.action.shape == (40, 12)
    assert traj.raw["qpos"].shape == (41, 19) and traj.reward.shape == (40,)
    assert traj.success == go1.success_from_raw(traj.raw)


def test_go1_native_matches_mjx(go1, go1_step, tmp_path):
    iface = Interface.from_text(PAPER_STYLE_GO1)
    d = save_policy(tmp_path / "p", _random_policy(go1, 64), obs_dim=64, action_dim=12,
                    config={"activation": "tanh", "discrete": False}, obs_norm=None)
    pol = load_policy(d)
    steps = 20
    mjx_raw, states, actions = _mjx_episode(go1, go1_step, iface, pol, steps, seed=4)
    assert np.abs(np.stack(actions)).max() > 0.2  # the policy really moves the legs
    native = rollout(go1, iface, pol, steps=steps, seed=4)
    q_mjx = np.stack([r["qpos"] for r in mjx_raw])
    # float32 MJX against float64 MuJoCo (and their solvers): measured, joints differ by
    # 7e-4 rad after one step and level off near 1.5e-2 rad (the PD loop bounds the drift),
    # the base by under 1.2 mm over 20 steps.
    err = np.abs(native.raw["qpos"] - q_mjx)
    assert err[1, 7:].max() < 2e-3 and err[:, 7:].max() < 3e-2, err.max(1)
    assert err[:, :3].max() < 3e-3, err[:, :3].max(1)
    # body rates: 6e-3 rad/s apart after one step, at most 0.18 rad/s over 20 (measured)
    gyro_err = np.abs(native.raw["gyro"] - np.stack([r["gyro"] for r in mjx_raw])).max(1)
    assert gyro_err[1] < 2e-2 and gyro_err.max() < 0.3, gyro_err
    # φ of the rebuilt raw state equals φ of the MJX state it came from
    observe, _ = interface_functions(go1, iface)
    for s in states[:3]:
        np.testing.assert_allclose(observe(go1.state_from_raw(go1.raw_from_state(s))),
                                   observe(s), atol=1e-6)


@pytest.fixture(scope="module")
def panda():
    return panda_track.make(max_steps=500)


@pytest.fixture(scope="module")
def panda_step(panda):
    return jax.jit(panda.step)


@pytest.fixture(scope="module")
def panda_run(panda, panda_step, tmp_path_factory):
    """One compiled MJX step and 8 steps of the native/MJX comparison (Panda's MJX step
    runs a few steps per second on the CPU)."""
    step = panda_step
    iface = Interface.from_text(PAPER_STYLE_PANDA)
    observe, _ = interface_functions(panda, iface)
    obs_dim = int(observe(panda.reset(jax.random.key(0))).shape[0])
    d = save_policy(tmp_path_factory.mktemp("panda-policy"), _random_policy(panda, obs_dim, gain=10.0),
                    obs_dim=obs_dim, action_dim=8,
                    config={"activation": "tanh", "discrete": False}, obs_norm=None)
    pol = load_policy(d)
    raws, states, actions = _mjx_episode(panda, step, iface, pol, 8, seed=2)
    return iface, pol, raws, states, actions


def test_panda_reset_and_target(panda, panda_run):
    _, _, raws, states, actions = panda_run
    s0, s8 = states[0], states[-1]
    assert s0.data.qpos.shape == (16,) and s0.data.ctrl.shape == (8,)
    p = {k: float(v) for k, v in s0.info["traj_params"].items()}
    assert 1 <= p["freq_x"] <= 3 and 0.8 <= p["freq_z"] <= 2
    pos, vel = panda_track.target(8 * 0.02, p, np)
    np.testing.assert_allclose(s8.info["target_pos"], pos, atol=1e-5)
    np.testing.assert_allclose(s8.info["target_vel"], vel, atol=1e-5)
    assert float(s8.info["step_count"]) == 8 and abs(float(s8.info["time"]) - 0.16) < 1e-6
    g = np.asarray(s8.info["gripper_pos"])
    assert abs(float(s8.info["gripper_target_dist"]) - np.linalg.norm(g - pos)) < 1e-5
    assert np.abs(np.asarray(s8.data.ctrl[:7]) - np.asarray(s0.data.ctrl[:7])).max() > 0.02
    for name, shape in panda_track.RAW_FIELDS.items():
        assert np.shape(raws[-1][name]) == shape, name


@pytest.mark.parametrize("source", ["default", "paper"])
def test_panda_interfaces_on_real_states(panda, panda_run, source):
    _, _, _, states, actions = panda_run
    stack = lambda xs: jax.tree.map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
    trans = (stack(states[:-1]), jnp.asarray(np.stack(actions)), stack(states[1:]))
    iface = (Interface(panda.default_observation, panda.default_reward) if source == "default"
             else Interface.from_text(PAPER_STYLE_PANDA))
    checked = trace_interface(iface, panda.constants, lambda: trans)
    assert run_checks(checked, *trans) == []
    assert checked.obs_dim == (20 if source == "default" else 31)


def test_panda_native_matches_mjx(panda, panda_run):
    iface, pol, raws, _, _ = panda_run
    native = rollout(panda, iface, pol, steps=8, seed=2)
    err = np.abs(native.raw["qpos"][:, :9] - np.stack([r["qpos"][:9] for r in raws]))
    assert err.max() < 2e-3, err.max(0)
    np.testing.assert_allclose(native.raw["target_pos"], np.stack([r["target_pos"] for r in raws]),
                               atol=1e-5)
    assert native.metric["steps"] == 8 and not native.success  # 8 of 500 steps is no success


def test_a_batched_mjx_step_calls_no_lapack_on_the_cpu(go1):
    # jaxlib's LAPACK Cholesky can wedge XLA's CPU pool inside MJX (limen/training/cpu_linalg.py):
    # the lowering this process installed (conftest, as every entry point does) replaces it.
    keys = jax.random.split(jax.random.key(0), 64)
    states = jax.vmap(go1.reset)(keys)
    text = jax.jit(jax.vmap(go1.step)).lower(keys, states, jnp.zeros((64, 12))).as_text()
    assert "lapack" not in text  # without cpu_linalg: lapack_spotrf_ffi, lapack_strsm_ffi


@pytest.mark.parametrize("which", ["go1", "panda"])
def test_the_builder_steps_the_task_as_the_task_before_it(which, request):
    """The physics state and every info entry of 3 resets and 20 random steps, against the
    fixture that the task made before it was rewritten on limen.authoring
    (tests/task_trace.py), with the module's compiled step."""
    import task_trace

    task, step = request.getfixturevalue(which), request.getfixturevalue(f"{which}_step")
    name = task.name
    got = task_trace.trace(task, step)
    assert task_trace.differences(name, got) == []
    # The tolerance allows another CPU's rounding, not a 0.1 % change of the velocities.
    moved = {**got, "step/data.qvel": got["step/data.qvel"] * 1.001}
    assert [d.split(":")[0] for d in task_trace.differences(name, moved)] == ["step/data.qvel"]
