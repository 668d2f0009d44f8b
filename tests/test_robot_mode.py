"""Robot mode (``--observe robot``, limen/core/mode.py): φ reads only the task's sensors,
as its sensor model reads them, and is refused before training when it reads anything
else; the offline mutator proposes deployable φs only; the sensor noise is reproducible
and has its declared statistics; the critic reads the privileged state, the exported
actor does not.

Real states come from each task's native MuJoCo twin, rebuilt as a bag replay would
(tests/test_mujoco_genes.py), with an episode's sensor errors drawn onto them: seconds,
where sampling an MJX rollout compiles for minutes."""

import json
import random
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from limen.core import sensors as S  # noqa: E402
from limen.core.results import EvalResult  # noqa: E402
from limen.mutators import MutationContext, make_mutator  # noqa: E402
from limen.core.mode import Sensed, add_sensor_errors, robot_task  # noqa: E402
from limen.safety.program import Interface, Rejected, run_checks, trace_interface  # noqa: E402
from limen_tasks import go1_push, panda_track, reacher_reach  # noqa: E402
from test_mujoco_genes import native_transitions  # noqa: E402

MAKERS = {"go1-push": go1_push, "panda-track": panda_track, "reacher-reach": reacher_reach}


@pytest.fixture(scope="module", params=["go1-push", "panda-track"])
def case(request):
    """(robot-mode task, its real transitions with sensor errors drawn)."""
    sim = MAKERS[request.param].make()
    task = robot_task(sim)
    states, actions, nxt = native_transitions(sim, episodes=2, steps=60)
    key = jax.random.key(3)
    return task, (add_sensor_errors(task, states, key), actions, add_sensor_errors(task, nxt, key))


def _trace(task, observation, trans):
    return trace_interface(Interface(observation, task.default_reward), task.constants,
                           lambda: trans, task.sense, task.sensors)


def _phi(expr):
    return f"import jax.numpy as jnp\n\n\ndef get_observation(state):\n    return jnp.ravel({expr})\n"


@pytest.fixture(scope="module")
def go1_case():
    sim = go1_push.make()
    task = robot_task(sim)
    states, actions, nxt = native_transitions(sim, episodes=1, steps=30)
    key = jax.random.key(0)
    return task, (add_sensor_errors(task, states, key), actions, add_sensor_errors(task, nxt, key))


@pytest.mark.parametrize("expr, field", [
    ('state.info["push_force"] / 100.0', 'state.info["push_force"]'),
    ("state.data.qpos[:2]", "state.data.qpos"),
    ('state.sensors["push_force"]', "state.sensors['push_force']"),
])
def test_a_robot_phi_that_reads_what_the_robot_cannot_sense_is_refused(go1_case, expr, field):
    task, trans = go1_case
    with pytest.raises(Rejected) as e:
        _trace(task, _phi(expr), trans)
    assert e.value.stage == "sensors"
    msg = e.value.message
    assert field in msg, msg
    for name in ("joint_pos (12,)", "gyro (3,)", "odom_xy (2,)", "body_vel (3,)"):
        assert name in msg  # the sensors it may read instead
    if "sensors" in expr:
        return
    # the same program is a fine sim-mode φ: the refusal is robot mode's
    sim_trans = tuple(t._replace(sim=None) if hasattr(t, "sim") else t for t in trans)
    assert trace_interface(Interface(_phi(expr), task.default_reward), task.constants,
                           lambda: sim_trans).obs_dim >= 2


def test_the_robot_default_reads_sensors_and_the_reward_keeps_the_full_state(go1_case):
    task, trans = go1_case
    checked = _trace(task, task.default_observation, trans)
    assert checked.obs_dim == 48 and run_checks(checked, *trans) == []
    states = trans[0]
    one = jax.tree.map(lambda x: x[0], states)
    seen = task.sense(one)
    assert isinstance(seen, Sensed) and set(seen.sensors) == set(go1_push.SENSORS)
    assert "push_force" not in seen.sensors and not hasattr(seen, "info")
    # a reward that reads the push and the true position is allowed
    reward = ("import jax.numpy as jnp\n\n\ndef compute_reward(state, action, next_state):\n"
              "    return -jnp.linalg.norm(next_state.info['pos_xy']) "
              "- 0.01 * jnp.linalg.norm(next_state.info['push_force'])\n")
    trace_interface(Interface(task.default_observation, reward), task.constants,
                    lambda: trans, task.sense, task.sensors)
    assert "state.sensors" in task.state_doc and "push_force" in task.state_doc


def test_fifty_offline_proposals_in_robot_mode_read_only_sensors_and_pass(case):
    task, trans = case
    m = make_mutator("offline")
    parent = {"id": "c0000", "meta": {}, "fitness": 0.0}
    parents = [parent]
    rng = random.Random(5)
    for i in range(3):
        p = m.propose(MutationContext(task, parents[-1], rng=rng))
        parents.append({"id": f"c{i + 1}", "meta": p.meta, "fitness": 0.1 * i})
    seen = set()
    for i in range(50):
        p = m.propose(MutationContext(task, parents[i % 4], top=parents[1:],
                                      rng=random.Random(100 + i)))
        phi = p.interface.observation.split("def get_observation", 1)[1].split("def ", 1)[0]
        assert "state.info" not in phi and "state.data" not in phi, phi
        checked = _trace(task, p.interface.observation, trans)
        notes = run_checks(checked, *trans)
        assert not [n for n in notes if "NaN" in n], notes
        seen.update(p.meta["genome"]["obs"])
    assert len(seen) >= 6  # the proposals do explore the sensor features


def test_the_checks_sense_the_sample_once_and_see_what_training_sees(go1_case):
    """run_checks compiles φ alone on states sensed once per task (the sensor model costs
    more to compile than a φ): the same values as φ∘sense, the form the trainer compiles."""
    from limen.safety.program import observed_on

    task, trans = go1_case
    states = trans[0]
    checked = _trace(task, task.default_observation, trans)
    observe, seen = observed_on(checked, states)
    assert observe is checked.reads and isinstance(seen, Sensed)
    np.testing.assert_allclose(jax.vmap(observe)(seen), jax.vmap(checked.get_observation)(states),
                               rtol=1e-5, atol=1e-6)  # float32 rounding, fused or not
    other = _trace(task, _phi('state.sensors["gyro"]'), trans)
    assert observed_on(other, states)[1] is seen  # sensed once, not per candidate


def _fake_state(n_joints=12):
    """A go1-shaped state whose every true reading is zero, for the sensor model alone."""
    from limen.authoring.mujoco_state import Data, State

    data = Data(jnp.zeros(7 + n_joints), jnp.zeros(6 + n_joints), jnp.zeros(n_joints),
                jnp.zeros(n_joints))
    info = {"gyro": jnp.zeros(3), "gravity": jnp.zeros(3), "last_act": jnp.zeros(12),
            "local_linvel": jnp.zeros(3), "pos_xy": jnp.zeros(2), "heading": jnp.zeros(()),
            "step_count": jnp.zeros((), jnp.int32)}
    return State(data, info, None)


def test_sensor_noise_is_reproducible_from_the_key_and_has_its_declared_statistics():
    sensors, dt, steps = go1_push.SENSORS, go1_push.CTRL_DT, 50
    state = _fake_state()

    def episode(key):
        """The readings of steps 1..steps of one episode on a still robot."""
        def body(errors, count):
            errors = S.advance_errors(sensors, errors, count, dt)
            return errors, S.readings(sensors, state, errors, count)
        _, out = jax.lax.scan(body, S.initial_errors(sensors, key), jnp.arange(1, steps + 1))
        return out

    run = jax.jit(jax.vmap(episode))
    keys = jax.random.split(jax.random.key(11), 4000)
    got = run(keys)
    again = run(keys)
    assert all(np.array_equal(got[n], again[n]) for n in sensors)  # the same key, the same
    other = run(jax.random.split(jax.random.key(12), 4000))
    assert not np.array_equal(got["gyro"], other["gyro"])
    for name, s in sensors.items():
        r = np.asarray(got[name], np.float64)  # (episodes, steps, ...)
        if not (s.noise or s.bias or s.drift):
            assert np.all(r == 0.0), name  # an exact sensor reads the truth
            continue
        # across episodes at one step: var = bias^2 + drift^2 t + noise^2
        t = steps * dt
        want = s.bias ** 2 + s.drift ** 2 * t + s.noise ** 2
        var = r[:, -1].var(axis=0).mean()
        assert abs(var / want - 1.0) < 0.1, (name, var, want)
        # within an episode the bias stays: step-to-step differences hold noise and drift only
        diff = np.diff(r, axis=1).var(axis=(0, 1)).mean()
        assert abs(diff / (2 * s.noise ** 2 + s.drift ** 2 * dt + 1e-30) - 1.0) < 0.1, name
        assert abs(r.mean()) < 5 * np.sqrt(want / r[:, -1].size) + 1e-9, name  # unbiased


# The reacher budget of the CLI tests below, and of the critic test, which compiles its
# graphs first: one budget, so that they share the compiles.
CLI_BUDGET = {"full_steps": 1024, "cascade_steps": 1024, "num_envs": 16, "num_steps": 16,
              "chunks": 1, "seeds": 1, "eval_episodes": 4}
CLI_FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in CLI_BUDGET.items()]


def test_the_critic_reads_the_privileged_state_and_the_exported_actor_does_not(tmp_path):
    from limen.training.policy import load_policy
    from limen.core.task import Budget
    from limen.training.config import config_for
    from limen.training.evaluate import check, save_best_policy, with_privileged, _transitions
    from limen.training.trainer import compile_trainer, make_trainer

    task = robot_task(reacher_reach.make())
    checked = check(task, Interface(task.default_observation, task.default_reward))
    observe, extra = with_privileged(task, checked, _transitions(task))
    assert checked.obs_dim == 6 and extra == 6  # robot φ: 6 sensed; privileged: the sim φ
    # The CLI tests' budget, compiled as a worker compiles a candidate: the graphs this
    # test compiles are the ones their robot default trains on (XLA's cache serves them).
    budget = Budget(**CLI_BUDGET, cascade_threshold=0.0)
    cfg = config_for(task)
    trainer = make_trainer(task, observe, checked.compute_reward, checked.obs_dim, budget, cfg,
                           extra)
    _, advance, runner, _ = compile_trainer(trainer, jax.random.split(jax.random.key(0), 1))
    actor, critic = runner.params["actor"][0]["w"], runner.params["critic"][0]["w"]
    assert actor.shape[1] == 6 and critic.shape[1] == 12  # (seeds, inputs, hidden)
    before = np.asarray(critic[0, 6:])
    runner, _ = advance(runner)
    after = np.asarray(runner.params["critic"][0]["w"][0, 6:])
    assert not np.allclose(before, after)  # the privileged inputs shape the value
    out = EvalResult(per_seed=[0.0])
    d = save_best_policy(tmp_path / "policy", task, Interface(task.default_observation,
                         task.default_reward), checked, runner, out, cfg)
    meta = json.loads((d / "policy.json").read_text())
    assert meta["obs_dim"] == 6
    policy = load_policy(d)
    assert policy.obs_mean.shape == (6,)
    action = policy.act(np.zeros(6, np.float32))  # φ alone runs the actor
    assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)


def test_evolve_in_robot_mode_records_the_mode_and_evolves_sensor_programs(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--task", "reacher-reach",
                        "--observe", "robot", "--mutator", "offline", "--iterations", "1",
                        *CLI_FLAGS, "--seconds", "600", "--out", str(out)],
                       capture_output=True, text=True, timeout=700)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert json.loads((out / "run.json").read_text())["observe"] == "robot"
    recs = [json.loads(x) for x in (out / "candidates.jsonl").read_text().splitlines()]
    assert [x["id"] for x in recs] == ["c0000", "c0001"]
    assert all(x["ok"] and x["observe"] == "robot" for x in recs), recs
    assert recs[0]["observation"] == reacher_reach.ROBOT_OBSERVATION
    child = (out / "code" / "c0001.py").read_text()
    phi = child.split("def get_observation", 1)[1].split("def compute_reward", 1)[0]
    assert "state.sensors" in phi and "state.info" not in phi
    # a resumed run keeps its mode: asking for the other is refused, not mixed
    r = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--task", "reacher-reach",
                        "--out", str(out), "--resume", "--iterations", "2", "--observe", "sim"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "keeps its mode (robot)" in r.stdout + r.stderr


def test_a_native_rollout_in_robot_mode_reads_the_sensor_draws_of_mjx():
    """limen.jobs.rollout on the native twin: φ's sensor readings are the MJX robot task's
    for the same seed (the same error draws on float64 physics), step by step."""
    from limen.training.policy import load_policy, save_policy
    from limen.jobs.rollout import interface_functions, rollout
    from limen.training.mlp import init_policy

    import dataclasses

    # nominal dynamics here: the native twin transfers to those, not to an episode's draw
    task = robot_task(dataclasses.replace(reacher_reach.make(max_steps=12), dynamics=None))
    params = init_policy(jax.random.key(1), 6, 2, (16,))
    params["actor"][-1]["w"] = params["actor"][-1]["w"] * 50.0  # actions far from 0
    import tempfile
    d = save_policy(tempfile.mkdtemp(), params, obs_dim=6, action_dim=2,
                    config={"activation": "tanh", "discrete": False})
    policy = load_policy(d)
    iface = Interface(task.default_observation, task.default_reward)
    traj = rollout(task, iface, policy, seed=4)
    assert traj.sensed is not None and set(traj.sensed) == set(reacher_reach.SENSORS)
    assert traj.sensed["joint_pos"].shape == (13, 2)  # T + 1 states

    observe, _ = interface_functions(task, iface)
    step = jax.jit(task.step)
    state = jax.jit(task.reset)(jax.random.key(4))
    for t in range(12):
        seen = task.sense(state)
        for n in reacher_reach.SENSORS:
            np.testing.assert_allclose(traj.sensed[n][t], np.asarray(seen.sensors[n]),
                                       atol=2e-4, err_msg=f"{n} at step {t}")
        np.testing.assert_allclose(traj.obs[t], np.asarray(observe(seen)), atol=2e-4)
        state = step(None, state, jnp.asarray(traj.action[t])).state
    truth = traj.raw["qpos"]
    if bool(jax.jit(task.reset)(jax.random.key(4)).sim["lag"]):  # φ read one step late
        truth = np.concatenate([truth[:1], truth[:-1]])
    noisy = traj.sensed["joint_pos"] - truth
    assert 0.002 < np.std(noisy) < 0.01  # the encoders' noise (std 0.005) is in the readings


def test_a_transfer_compiles_its_programs_once_not_per_episode():
    """A transfer of 100 episodes must not compile φ, R and the sensor streams 100 times
    (on a GPU host that made one transfer take minutes): 4 episodes compile what 1 does."""
    import dataclasses

    from compiles import Compiles
    from limen.jobs.transfer import transfer

    task = robot_task(dataclasses.replace(reacher_reach.make(max_steps=8), dynamics=None))
    iface = Interface(task.default_observation, task.default_reward)

    class Still:
        def act(self, obs, rng=None):
            return np.zeros(task.action_dim, np.float32)

    compiles = Compiles()
    transfer(task, iface, Still(), 1)  # warm: what any transfer compiles
    counts = []
    for episodes in (1, 4):
        compiles.count, compiles.on = 0, True
        result = transfer(task, iface, Still(), episodes)
        compiles.on = False
        assert result["episodes"] == episodes and result["mean_steps"] == 8
        counts.append(compiles.count)
    assert counts[0] == counts[1], counts


def test_eval_transfer_rolls_the_policy_out_natively_in_robot_mode(tmp_path):
    """limen eval --transfer, then limen transfer of the saved bundle (training on a GPU,
    the transfer on another machine's CPU): the same episodes, in the bundle's mode."""
    iface = tmp_path / "robot_default.py"
    iface.write_text(reacher_reach.ROBOT_OBSERVATION + "\n\n" + reacher_reach.DEFAULT_REWARD)
    bundle = tmp_path / "bundle"
    r = subprocess.run([sys.executable, "-m", "limen.cli", "eval", "--task", "reacher-reach",
                        "--observe", "robot", "--interface", str(iface), "--transfer", "3",
                        "--policy", str(bundle),
                        *CLI_FLAGS, "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    result = json.loads(r.stdout)
    moved = result["transfer"]
    assert moved["episodes"] == 3 and moved["observe"] == "robot", moved
    assert 0.0 <= moved["success"] <= 1.0 and moved["mean_steps"] == 100
    kept = json.loads((bundle / "transfer.json").read_text())  # the bundle keeps its transfer
    assert (kept["success"], kept["mjx_success"]) == (moved["success"], max(result["per_seed"]))
    (bundle / "transfer.json").unlink()
    again = subprocess.run([sys.executable, "-m", "limen.cli", "transfer", str(bundle),
                            "--episodes", "3", "--json"],
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    later = json.loads(again.stdout)
    assert json.loads((bundle / "transfer.json").read_text())["success"] == later["success"]
    assert later["task"] == "reacher-reach" and later["observe"] == "robot", later
    assert (later["success"], later["mean_steps"]) == (moved["success"], moved["mean_steps"])
    assert later["mjx_success"] == max(result["per_seed"])
    # the policy's φ reads the sensors: rolling it in sim mode is refused, saying why
    sim = subprocess.run([sys.executable, "-m", "limen.cli", "transfer", str(bundle),
                          "--episodes", "1", "--observe", "sim"],
                         capture_output=True, text=True, timeout=600)
    assert sim.returncode == 2 and "trained in robot mode" in sim.stderr, sim.stderr


def test_check_task_checks_the_robot_default_and_every_sensor_feature():
    import dataclasses

    from limen.task_tools.check import check_robot
    from limen.task_tools.check_report import TaskReport

    sim = reacher_reach.make()
    trans = native_transitions(sim, episodes=1, steps=40)
    report = TaskReport(sim.name, sim.name, sim.family)
    check_robot(report, sim, trans)
    found = report.of("robot")
    assert found and all(f.status == "ok" for f in found), [f.detail for f in found]
    assert {"robot_observation", "to_target", "joint_pos"} <= {f.name for f in found}
    # a robot feature that reads simulator state is a finding naming it and the field
    hints = {**sim.offline, "robot_features": {**sim.offline["robot_features"],
                                               "cheat": (1, 'state.info["dist"]')}}
    broken = dataclasses.replace(sim, offline=hints)
    report = TaskReport(sim.name, sim.name, sim.family)
    check_robot(report, broken, trans)
    bad = [f for f in report.of("robot") if f.status == "fail"]
    assert [f.name for f in bad] == ["cheat"] and 'state.info["dist"]' in bad[0].detail
    port = next(f for f in found if f.name == "robot_port")
    assert "dropped when ported: hold, time, target_polar" in port.detail, port.detail
    # a port table naming no robot feature is a finding too
    hints = {**sim.offline, "robot_port": {**sim.offline["robot_port"], "hold": "hold_steps"}}
    report = TaskReport(sim.name, sim.name, sim.family)
    check_robot(report, dataclasses.replace(sim, offline=hints), trans)
    bad = [f for f in report.of("robot") if f.status == "fail"]
    assert [f.name for f in bad] == ["robot_port"] and "hold_steps" in bad[0].detail


def test_robot_mode_draws_each_episodes_dynamics_and_latency():
    """Robustness in the fitness: each robot-mode episode has its own masses and motor
    strength (the task's ``dynamics`` hook) and, one episode in two, φ reads the sensors
    one control step late."""
    sim = reacher_reach.make(max_steps=12)
    task = robot_task(sim)
    nominal = np.asarray(sim.simulator[1].body_mass)
    states = jax.jit(jax.vmap(task.reset))(jax.random.split(jax.random.key(0), 64))
    ratio = np.asarray(states.sim["dynamics"]["body_mass"]) / np.where(nominal > 0, nominal, 1)
    moved = ratio[:, nominal > 0]
    assert np.all((moved >= 0.9) & (moved <= 1.1)) and moved.std() > 0.03
    lag = np.asarray(states.sim["lag"])
    assert 0.25 < lag.mean() < 0.75
    step = jax.jit(task.step)
    pick = lambda i: jax.tree.map(lambda x: x[i], states)  # noqa: E731
    lagging, prompt = int(np.argmax(lag)), int(np.argmin(lag))
    action = jnp.array([1.0, -1.0])
    for i, late in ((lagging, True), (prompt, False)):
        s0 = pick(i)
        s1 = step(None, s0, action).state
        same = np.allclose(task.sense(s1).sensors["joint_vel"], task.sense(s0).sensors["joint_vel"])
        assert same == late  # a lagging episode's φ sees step 0's readings at step 1
    # the drawn dynamics do act: the same state and action under another draw moves otherwise
    s0 = pick(prompt)
    other = s0._replace(sim={**s0.sim, "dynamics": pick(lagging).sim["dynamics"]})
    a, b = step(None, s0, action).state, step(None, other, action).state
    assert not np.allclose(a.data.qvel, b.data.qvel)
    again = step(None, s0, action).state
    np.testing.assert_array_equal(np.asarray(a.data.qvel), np.asarray(again.data.qvel))


def test_the_sim_nodes_rollout_job_rolls_a_robot_mode_candidate_out_on_its_sensors(tmp_path):
    """What the evolve node asks of a sim at the end of a robot-mode run: the best policy's
    episode, φ on the sensor model's readings, kept for the robot-mode bag."""
    from limen.rosio.bags import Trajectory, read_bag, write_bag
    from limen.training.policy import save_policy
    from limen.jobs.sim import rollout_job
    from limen.training.mlp import init_policy

    save_policy(tmp_path / "p", init_policy(jax.random.key(2), 6, 2, (16,)), obs_dim=6,
                action_dim=2, config={"activation": "tanh", "discrete": False})
    v = rollout_job("reacher-reach", reacher_reach.ROBOT_OBSERVATION,
                    reacher_reach.DEFAULT_REWARD, {}, {}, 3, str(tmp_path / "p"),
                    observe="robot")
    assert set(v["sensed"]) == set(reacher_reach.SENSORS) and v["obs"].shape == (100, 6)
    traj = Trajectory(v["raw"], v["obs"], v["action"], v["reward"], v["success"],
                      sensed=v["sensed"])
    back = read_bag(write_bag(tmp_path / "bag", traj, "reacher-reach", dt=v["ctrl_dt"]))
    np.testing.assert_allclose(back.sensed["joint_pos"], v["sensed"]["joint_pos"], atol=1e-6)


# ---- --seed-from: a sim-mode run's best carried onto the sensors (limen/mutators/port.py)

def test_every_sim_feature_has_a_declared_robot_reading_and_the_ported_phi_passes(case):
    """The task's robot_port table answers for each sim-mode feature, and a genome of every
    sim feature, carried over, is a φ of sensors only that the robot-mode check passes."""
    from limen.mutators.port import port

    task, trans = case
    sim = MAKERS[task.name].make()
    table = sim.offline["robot_port"]
    assert set(table) == set(sim.offline["features"]), "robot_port must answer for every feature"
    genome = {"obs": list(sim.offline["features"]), "reward": {"success": 1.0}}
    record = {"id": "c0042", "fitness": 0.5, "meta": {"genome": genome},
              "observation": "", "reward": ""}
    p = port(task, record, "some-sim-run", "sim")
    kept = [table[f] for f in genome["obs"] if table[f] is not None]
    assert p.meta["genome"]["obs"] == list(dict.fromkeys(kept))
    assert p.meta["genome"]["reward"] == {"success": 1.0}
    assert p.meta["ported_from"] == {"run": "some-sim-run", "id": "c0042", "observe": "sim",
                                     "fitness": 0.5}
    dropped = [f for f in genome["obs"] if table[f] is None]
    assert f"dropped {', '.join(dropped)}" in p.note
    phi = p.interface.observation.split("def get_observation", 1)[1].split("def ", 1)[0]
    assert "state.info" not in phi and "state.data" not in phi, phi
    checked = _trace(task, p.interface.observation, trans)
    assert checked.obs_dim == sum(task.offline["features"][f][0] for f in p.meta["genome"]["obs"])


def _sim_run(path, records, task="go1-push"):
    from limen.core.store import RunStore

    store = RunStore(path)
    store.create({"task": task, "observe": "sim"})
    for r in records:
        store.append(r)
    return store


def test_a_robot_run_seeded_from_a_sim_run_opens_with_its_best_carried_over(tmp_path, go1_case):
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    task, trans = go1_case
    sim_genome = {"obs": ["linvel", "gyro", "gravity", "joint_pos", "push_force", "tilt"],
                  "reward": {"success": 1.0, "tilt": 1.0}}
    llm_phi = _phi('state.info["push_force"] / 100.0')  # an LLM's φ: no genome, reads the push

    def rec(cid, fitness, meta, obs=""):
        return {"id": cid, "iteration": int(cid[1:]), "ok": True, "obs_dim": 10,
                "reward_nodes": 20, "fitness": fitness, "meta": meta, "observation": obs,
                "reward": task.default_reward}

    _sim_run(tmp_path / "sim", [rec("c0000", 0.2, {}, task.default_observation),
                                rec("c0001", 0.9, {"genome": sim_genome}),
                                rec("c0002", 0.7, {}, llm_phi),
                                {"id": "c0003", "iteration": 3, "ok": False, "fitness": 0.99}])
    settings = Settings(task="go1-push", observe="robot", iterations=4,
                        seed_from=str(tmp_path / "sim"), seed_n=2)
    evo = Evolution(settings, RunStore(tmp_path / "robot"))
    evo.resume()
    first, failed = evo.propose(1)  # the best: c0001's genome on the sensors
    assert failed is None and first["mutator"] == "port" and first["parent"] is None
    assert first["meta"]["ported_from"]["id"] == "c0001"
    assert first["meta"]["genome"] == {
        "obs": ["body_vel", "gyro", "gravity", "joint_offset", "tilt"],
        "reward": {"success": 1.0, "tilt": 1.0}}
    assert "linvel->body_vel" in first["note"] and "dropped push_force" in first["note"]
    _trace(task, first["observation"], trans)  # deployable: the robot check passes
    second, failed = evo.propose(2)  # the LLM's φ as written, which the check refuses
    assert failed is None and second["observation"] == llm_phi
    assert "as written" in second["note"]
    with pytest.raises(Rejected) as e:
        _trace(task, second["observation"], trans)
    assert 'state.info["push_force"]' in e.value.message
    third, failed = evo.propose(3)  # past --seed-n: the offline mutator as usual
    assert failed is None and third["mutator"] == "offline"
    assert "ported_from" not in third["meta"]
    saved = json.loads((tmp_path / "robot" / "run.json").read_text())
    assert saved["seed_from"] == str(tmp_path / "sim") and saved["seed_n"] == 2
    # resumed past its seeds (on another machine, say), the run no longer reads the source
    shutil.rmtree(tmp_path / "sim")
    store = RunStore(tmp_path / "robot")
    again = Evolution(Settings.of_run(store), store)
    again.resume()
    fourth, failed = again.propose(4)
    assert failed is None and fourth["mutator"] == "offline"


def test_seed_from_a_run_of_another_task_fails_before_anything_runs(tmp_path):
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    _sim_run(tmp_path / "sim", [], task="reacher-reach")
    settings = Settings(task="go1-push", observe="robot", seed_from=str(tmp_path / "sim"))
    with pytest.raises(ValueError, match="a run of task 'reacher-reach', not 'go1-push'"):
        Evolution(settings, RunStore(tmp_path / "robot"))
    with pytest.raises(ValueError, match="no run there"):
        Evolution(Settings(task="go1-push", observe="robot", seed_from=str(tmp_path / "none")),
                  RunStore(tmp_path / "robot2"))


def test_reacher_port_table_answers_for_every_feature_with_robot_features():
    sim = reacher_reach.make()
    robot = robot_task(sim)
    table = sim.offline["robot_port"]
    assert set(table) == set(sim.offline["features"])
    assert {v for v in table.values() if v} <= set(robot.offline["features"])
