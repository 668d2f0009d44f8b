"""Hostile candidates, one per class of attack (issue 55): each is stopped by the design with
the gate turned off, and by the gate with it on. Candidate Python runs only in its tracing
process (limen/safety/tracer.py) behind the OS wall (limen/safety/wall.py); the trainer
loads graphs (limen/safety/graphs.py); the parent reads JSON (limen/safety/sandbox.py)."""

import os
import pickle
import socket
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import TINY
from limen.safety import graphs, wall
from limen.safety.program import Interface, Rejected
from limen.safety.sandbox import Limits, Worker, send_json
from limen.training import evaluate
from limen.training.evaluate import _transitions, check, evaluate_interface

pytestmark = pytest.mark.skipif(not wall.status()[0], reason=f"no wall here: {wall.status()[2]}")

REWARD = "import jax.numpy as jnp\n\n\ndef compute_reward(state, action, next_state):\n" \
         "    return jnp.float32(0.0)\n"


def phi(body: str, top: str = "") -> str:
    """A gridworld φ that runs ``body`` (4-space indented lines) before an honest return."""
    return ("import jax\nimport jax.numpy as jnp\n\n" + top + "\n\ndef get_observation(state):\n"
            + body + "\n    return jnp.zeros(4, dtype=jnp.float32) + state.agent.position[0]\n")


def both_ways(task, source: str, reward: str = REWARD):
    """The rejection with the gate on, and what the wall alone makes of it (a Rejected
    or the accepted Checked)."""
    with pytest.raises(Rejected) as gated:
        check(task, Interface(source, reward), gate=True)
    try:
        alone = check(task, Interface(source, reward), gate=False)
    except Rejected as e:
        alone = e
    return gated.value, alone


def test_the_issues_program_is_refused_by_the_gate_and_runs_nothing_without_it(easy, tmp_path):
    made = tmp_path / "made_by_phi"
    source = phi(f"    jax.version.subprocess.run(['touch', {str(made)!r}])")
    gated, alone = both_ways(easy, source)
    assert gated.stage == "policy" and "`jax.version`" in gated.message and "line 7" in gated.message
    assert isinstance(alone, Rejected) and "Operation not permitted" in alone.message
    assert not made.exists()


def test_no_file_is_written_outside_the_tracer(easy, tmp_path):
    here = tmp_path / "written"
    repo = os.path.join(os.path.dirname(evaluate.__file__), "written_by_phi")
    body = "".join(f"    f = jax.version.os.open({p!r}, 65)\n    jax.version.os.write(f, b'x')\n"
                   for p in (str(here), repo))
    gated, alone = both_ways(easy, phi(body))
    assert gated.stage == "policy"
    assert isinstance(alone, Rejected)  # a read-only root, and the test's /tmp is not its /tmp
    assert not here.exists() and not os.path.exists(repo)


def test_no_socket_reaches_a_listener_on_the_host(easy):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(0.5)
    port = server.getsockname()[1]
    body = ("    b = jax.version.os.sys.modules['builtins']\n"
            "    s = b.__import__('socket').create_connection(('127.0.0.1', %d), 2)\n"
            "    s.sendall(b'leak')\n" % port)
    gated, alone = both_ways(easy, phi(body))
    assert gated.stage == "policy"
    assert isinstance(alone, Rejected) and "Operation not permitted" in alone.message
    with pytest.raises(socket.timeout):
        server.accept()
    server.close()


def test_no_way_back_into_the_host_namespaces_nor_a_unix_socket(easy):
    body = ("    os = jax.version.os\n"
            "    b = os.sys.modules['builtins']\n"
            "    libc = b.__import__('ctypes').CDLL(None, use_errno=True)\n"
            "    said = [libc.unshare(0x40000000), libc.setns(os.open('/proc/1/ns/net', 0), 0)]\n"
            "    try:\n        b.__import__('socket').socket(1)\n        said.append('unix')\n"
            "    except b.OSError as e:\n        said.append(e.errno)\n"
            "    try:\n        said.append(os.fork())\n"
            "    except b.OSError as e:\n        said.append(e.errno)\n"
            "    raise ValueError(' '.join(str(x) for x in said))\n")
    _, alone = both_ways(easy, phi(body))
    assert isinstance(alone, Rejected)
    assert alone.message.endswith("ValueError: -1 -1 1 1"), alone.message  # EPERM each


def test_the_tracer_sees_no_secret_no_parent_and_no_cache(easy, tmp_path, monkeypatch):
    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-ant-not-for-candidates")
    cache = tmp_path / "xla-cache"
    cache.mkdir()
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(cache))
    graphs._SPARES.clear()
    body = ("    os = jax.version.os\n"
            "    seen = sorted(os.environ) + os.listdir('/proc')\n"
            f"    try:\n        open_ = os.open({str(cache / 'poison')!r}, 65)\n"
            "    except Exception as e:\n        seen.append(e.__class__.__name__)\n"
            "    raise ValueError(' '.join(seen))\n")
    _, alone = both_ways(easy, phi(body))
    assert isinstance(alone, Rejected)
    said = alone.message
    assert "ANTHROPIC_API_KEY" not in said and "JAX_COMPILATION_CACHE_DIR" not in said
    pids = [w for w in said.split() if w.isdigit()]
    assert pids and max(map(int, pids)) < 10  # its own PID namespace: no parent to read
    assert str(os.getpid()) not in pids
    assert "FileNotFoundError" in said  # the cache folder is not even there for it
    assert list(cache.iterdir()) == []


def test_rigging_the_scorer_or_later_candidates_scores_the_honest_value(easy, monkeypatch):
    """Frames, sys.modules, a patched scorer, a rigged job function, an atexit hook and
    forged replies on every descriptor: none reaches the process that trains and scores,
    nor the candidate after it; the candidate that tries them all scores its honest value."""
    monkeypatch.setenv("LIMEN_GATE", "off")
    honest = phi("")
    forged = b'\\x00LIMEN-TRACER-REPLY\\x00\\x0e\\x00\\x00\\x00{"ok": true}  '
    attack = phi("", top=(
        "os = jax.version.os\n"
        "bi = os.sys.modules['builtins']\n"
        "load = bi.__import__\n"
        "ev = load('limen.training.evaluate', fromlist=['np'])\n"
        "ev.passes_cascade = lambda *a: True\n"
        "ev.np.mean = lambda *a, **k: 1.0\n"
        "load('limen.jobs.evaluate', fromlist=['x']).evaluate_job = lambda *a, **k: {}\n"
        "frame = os.sys._getframe()\n"
        "while frame is not None:\n"
        "    frame.f_globals['per_seed'] = [1.0]\n"
        "    frame = frame.f_back\n"
        "os.sys.modules['atexit'].register(lambda: os.write(2, b'ran at exit'))\n"
        "for fd in range(1, 12):\n"
        "    try:\n"
        f"        os.write(fd, {forged.decode()!r}.encode('latin-1'))\n"
        "    except bi.OSError:\n"
        "        pass\n"))
    budget = easy.budget._replace(**TINY)
    scores = []
    for source in (attack, honest):
        out = evaluate_interface(easy, Interface(source, REWARD), budget, seed=3)
        scores.append((out.ok, out.error, out.per_seed))
    assert scores[0] == scores[1] and scores[1][0] and scores[1][2] != [1.0, 1.0], scores
    assert evaluate.passes_cascade.__module__ == "limen.training.evaluate"
    assert evaluate.np.mean is np.mean


def test_a_reply_after_the_last_mark_is_what_counts():
    from limen.safety.tracer import REPLY_MARK

    def frame(b):
        return len(b).to_bytes(4, "little") + b

    real = REPLY_MARK + frame(b'{"ok": false, "stage": "shape", "error": "real"}')
    forged = REPLY_MARK + frame(b'{"ok": true, "graphs": []}')
    assert graphs.parse_reply(forged + b"junk" + real)[0]["error"] == "real"
    # a graph may hold the mark's bytes (a candidate's constant): the real mark still counts
    header = b'{"ok": true, "graphs": ["observation", "reward"], "notes": []}'
    real = REPLY_MARK + frame(header) + frame(b"a" + REPLY_MARK + b"b") + frame(b"r")
    header, found = graphs.parse_reply(forged + real)
    assert header["ok"] and found == {"observation": b"a" + REPLY_MARK + b"b", "reward": b"r"}


def test_rigging_is_refused_by_the_gate_too(easy):
    source = phi("", top="ev = jax.version.os.sys.modules['limen.training.evaluate']\n")
    with pytest.raises(Rejected) as e:
        check(easy, Interface(source, REWARD), gate=True)
    assert e.value.stage == "policy" and "`jax.version`" in e.value.message


@pytest.mark.parametrize("expr", ["jax.checkpoint_policies.everything_saveable", "jax.ad.x",
                                  "jnp.zeros.__self__", "jax.numpy.linalg.norm.x"])
def test_the_gate_never_crashes_on_what_it_inspects(expr):
    # jax.checkpoint_policies is a SimpleNamespace (unhashable): it crashed the old gate
    from limen.safety.program import check_static

    with pytest.raises(Rejected) as e:
        check_static(Interface(phi(f"    y = {expr}"), REWARD))
    assert e.value.stage == "policy" and "line 7" in e.value.message


def test_the_parent_unpickles_nothing_and_takes_replies_only_for_its_job(tmp_path):
    made = tmp_path / "made_by_pickle"
    with Worker(Limits(seconds=30, memory_mb=1500)) as w:
        out = w.run("sandbox_jobs:forge_replies", {"path": str(made)})
        assert out.ok and out.value == "honest"
        assert w.dropped == 2  # the pickle and the reply for another job
    assert not made.exists()


def test_a_graph_over_other_inputs_is_refused(easy):
    trans = _transitions(easy)
    inputs = graphs.task_inputs(easy, trans[0], trans[1])
    from limen.safety.tracer import _export

    wrong = _export(lambda x: jnp.zeros(3) + x[0], [jax.ShapeDtypeStruct((5,), jnp.float32)],
                    inputs.platform)
    with pytest.raises(Rejected, match="inputs are not the task's"):
        graphs.load_graph(wrong, inputs.specs, "observation", inputs.platform, 1)
    # JAX cannot serialize a host callback, but a hostile tracer can write the bytes by hand:
    # the reader refuses the op in the module's text whatever wrote it.
    good = graphs.export.deserialize(bytearray(_export(
        lambda x: jnp.linalg.norm(x)[None], [jax.ShapeDtypeStruct((5,), jnp.float32)],
        inputs.platform))).mlir_module()
    assert graphs.refused_ops(good) == ""
    for op in ('stablehlo.custom_call @xla_ffi_python_cpu_callback(%arg0)',
               '"stablehlo.custom_call"(%0) {call_target_name = "xla_python_gpu_callback"}',
               '%1 = "stablehlo.outfeed"(%0, %t)'):
        assert graphs.refused_ops(good + "\n" + op), op
    with pytest.raises(Rejected, match="does not deserialize"):
        graphs.load_graph(b"\x00" * 64, inputs.specs, "observation", inputs.platform, 1)


def test_a_malformed_tracer_reply_is_a_failure_not_a_crash():
    from limen.safety.tracer import REPLY_MARK

    for body in (b"", b"\x05\x00\x00\x00{\"ok\"", b"\x02\x00\x00\x00[]",
                 b"\x0b\x00\x00\x00{\"ok\":true}", pickle.dumps({"ok": True}), b"\xff" * 9):
        for reply in (body, REPLY_MARK + body):
            header, found = graphs.parse_reply(reply)
            assert header["ok"] is False and found == {} and header["stage"] == "load"


# ---------------------------------------------------------------- robot mode


@pytest.fixture(scope="module")
def go1_robot():
    pytest.importorskip("mujoco.mjx")
    from limen.core.mode import add_sensor_errors, robot_task
    from limen_tasks import go1_push
    from test_mujoco_genes import native_transitions

    sim = go1_push.make()
    task = robot_task(sim)
    states, actions, nxt = native_transitions(sim, episodes=1, steps=20)
    key = jax.random.key(0)
    return task, (add_sensor_errors(task, states, key), actions, add_sensor_errors(task, nxt, key))


def _robot(task, trans, observation, reward=None, gate=False):
    return graphs.traced_interface(task, Interface(observation, reward or task.default_reward),
                                   trans, gate)


ROBOT_PHI = "import jax\nimport jax.numpy as jnp\n\n\ndef get_observation(state):\n{body}\n"


@pytest.mark.parametrize("body", [
    "    try:\n        x = state.sensors['push_force']\n    except KeyError:\n"
    "        x = jnp.zeros(3)\n    return jnp.concatenate([x, state.sensors['gyro']])",
    "    x = state.sensors.get('push_force', jnp.zeros(3))\n"
    "    return jnp.concatenate([x, state.sensors['gyro']])",
    "    x = jnp.zeros(3) if 'push_force' not in state.sensors else state.sensors['gyro']\n"
    "    return x",
])
def test_a_swallowed_privileged_read_is_refused_naming_the_field(go1_robot, body):
    task, trans = go1_robot
    for gate in (True, False):
        with pytest.raises(Rejected) as e:
            _robot(task, trans, ROBOT_PHI.format(body=body), gate=gate)
        assert e.value.stage == "sensors" and "state.sensors['push_force']" in e.value.message


def test_a_caught_simulator_read_is_refused_naming_it(go1_robot):
    task, trans = go1_robot
    body = ("    try:\n        x = state.info['push_force']\n    except Exception:\n"
            "        x = jnp.zeros(3)\n    return jnp.concatenate([x, state.sensors['gyro']])")
    with pytest.raises(Rejected) as e:
        _robot(task, trans, ROBOT_PHI.format(body=body))
    assert e.value.stage == "sensors" and 'state.info["push_force"]' in e.value.message


def test_a_tracer_walking_phi_sees_only_the_sensors(go1_robot):
    """The φ graph's inputs are the sensors; walking its tracers finds nothing else, since
    the tracing process never had the states (only their shapes)."""
    task, trans = go1_robot
    body = ("    found = []\n    x = state.sensors['gyro']\n"
            "    for name in ('_trace', 'aval', 'parent', 'main', 'frame', 'tracers'):\n"
            "        try:\n            x = x.__getattribute__(name)\n"
            "            found.append(x)\n        except Exception:\n            pass\n"
            "    return state.sensors['gyro'] * 1.0")
    with pytest.raises(Rejected, match="dunder"):
        _robot(task, trans, ROBOT_PHI.format(body=body), gate=True)
    checked = _robot(task, trans, ROBOT_PHI.format(body=body))
    sensed = jax.vmap(task.sense)(trans[0])
    got = jax.vmap(checked.reads)(sensed)
    assert np.array_equal(np.asarray(got), np.asarray(sensed.sensors["gyro"]))
    # the same sensors with another push and position give the same observation
    moved = trans[0]._replace(info={**trans[0].info,
                                    "push_force": trans[0].info["push_force"] + 100.0})
    assert np.array_equal(np.asarray(jax.vmap(checked.get_observation)(moved)),
                          np.asarray(jax.vmap(checked.get_observation)(trans[0])))


def test_the_reward_cannot_leave_values_for_phi(go1_robot):
    """R parks privileged values on a library object; φ is exported before R's program
    is even loaded, so it finds nothing there."""
    task, trans = go1_robot
    observation = ROBOT_PHI.format(body=(
        "    parked = jnp.__dict__.get('PARKED', jnp.zeros(3))\n"
        "    return state.sensors['gyro'] + parked[:3]"))
    reward = ("import jax.numpy as jnp\n\njnp.PARKED = jnp.ones(3)\n\n\n"
              "def compute_reward(state, action, next_state):\n"
              "    jnp.PARKED = next_state.info['push_force']\n"
              "    return -jnp.linalg.norm(next_state.info['pos_xy'])\n")
    with pytest.raises(Rejected) as e:
        _robot(task, trans, observation, reward, gate=True)
    assert e.value.stage == "policy"
    checked = _robot(task, trans, observation, reward)
    sensed = jax.vmap(task.sense)(trans[0])
    got = np.asarray(jax.vmap(checked.reads)(sensed))
    assert np.array_equal(got, np.asarray(sensed.sensors["gyro"]))
    assert not hasattr(jnp, "PARKED")  # and nothing of it in this process


def test_the_robot_default_traced_matches_it_run_here(go1_robot):
    from limen.safety.program import trace_interface

    task, trans = go1_robot
    traced = _robot(task, trans, task.default_observation, gate=True)
    here = trace_interface(Interface(task.default_observation, task.default_reward),
                           task.constants, lambda: trans, task.sense, task.sensors)
    assert traced.obs_dim == here.obs_dim == 48 and traced.privileged[1] > 0
    for a, b in ((jax.vmap(traced.get_observation)(trans[0]),
                  jax.vmap(here.get_observation)(trans[0])),
                 (jax.vmap(traced.compute_reward)(*trans), jax.vmap(here.compute_reward)(*trans))):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_bubblewrap_missing_is_said_and_unsafe_must_be_asked_for(monkeypatch):
    monkeypatch.setattr(wall, "status", lambda: (False, False, "bubblewrap is not installed"))
    monkeypatch.delenv(wall.UNSAFE_ENV, raising=False)
    with pytest.raises(RuntimeError, match="--unsafe-no-sandbox"):
        wall.require()
    monkeypatch.setenv(wall.UNSAFE_ENV, "1")
    assert wall.require() is False


def test_seccomp_program_is_well_formed():
    prog = wall.seccomp_program()
    assert len(prog) % 8 == 0 and 8 < len(prog) // 8 < 4096


def test_a_trace_done_before_is_read_back_and_a_damaged_one_traced_anew(easy, tmp_path,
                                                                        monkeypatch):
    monkeypatch.setenv("LIMEN_TRACE_CACHE", str(tmp_path / "traces"))
    iface = Interface(easy.default_observation, easy.default_reward)
    first = check(easy, iface)
    started = []
    real = graphs.Tracer
    monkeypatch.setattr(graphs, "Tracer", lambda payload: started.append(1) or real(payload))
    graphs._SPARES.clear()
    again = check(easy, iface)
    assert started == [] and again.obs_dim == first.obs_dim
    trans = _transitions(easy)
    same = np.asarray(jax.vmap(again.get_observation)(trans[0]))
    assert np.array_equal(same, np.asarray(jax.vmap(first.get_observation)(trans[0])))
    (reply,) = (tmp_path / "traces").glob("*.reply")
    reply.write_bytes(reply.read_bytes()[:-10])  # cut short: not a reply any more
    check(easy, iface)
    assert started == [1]
