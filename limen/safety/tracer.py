"""The tracing process: the only process that runs candidate Python, once, then exits.

Started inside the OS wall (:mod:`limen.safety.wall`) by :mod:`limen.safety.graphs`, it
imports JAX, seals itself (seccomp, limits), reads the task's abstract inputs, then one
candidate's sources; it runs the gate, loads φ and exports it (``jax.export``, batched
over a symbolic leading axis) against the abstract state, or in robot mode against the
abstract sensors alone; only then does it load R and export it. It writes back one JSON
header and the serialized graphs, never a pickle, and leaves by ``os._exit`` (no
``atexit`` a candidate registered runs). Whatever it writes is checked by the reader:
it is the candidate's word, not a fact.

Frames on stdin and stdout: a 4-byte little-endian length, then the bytes. stdin: the
task (a pickle from the trusted side), then the candidate (JSON). stdout: ``REPLY_MARK``,
the header (JSON: ``ok``, ``stage``/``error`` or ``obs_dim``/``notes``, ``graphs``), then
one frame per graph named in ``graphs``; whatever a candidate wrote there before is
skipped by the reader, and whatever it makes the reply say is checked there.
"""

from __future__ import annotations

import json
import os
import pickle
import struct
import sys

MAX_FRAME = 64 << 20
REPLY_MARK = b"\x00LIMEN-TRACER-REPLY\x00"  # the reader takes the reply after the last one


def read_frame(f, limit: int = MAX_FRAME) -> bytes:
    head = f.read(4)
    if len(head) != 4:
        raise EOFError("no frame")
    (n,) = struct.unpack("<I", head)
    if n > limit:
        raise ValueError(f"a frame of {n} bytes, over {limit}")
    data = f.read(n)
    if len(data) != n:
        raise EOFError("a short frame")
    return data


def write_frame(f, data: bytes) -> None:
    f.write(struct.pack("<I", len(data)) + data)
    f.flush()


class NotSensedRead(AttributeError):
    """A robot-mode φ read something that is not a sensor (recorded before it is raised)."""


class _SensorMap(dict):
    """``state.sensors`` in robot mode: a dict of the sensors' tracers whose every key
    asked for, by ``[]``, ``get`` or ``in``, is recorded, so a caught miss still counts."""

    def __init__(self, values: dict, asked: list):
        super().__init__(values)
        self._asked = asked

    def __getitem__(self, key):
        self._asked.append(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._asked.append(key)
        return super().get(key, default)

    def __contains__(self, key):
        self._asked.append(key)
        return super().__contains__(key)


class _Refused:
    """A field of the simulator that the robot does not sense: reading into it records
    the read (``state.data.qpos``, ``state.info["push_force"]``) and raises."""

    def __init__(self, path: str, seen: list):
        self._path, self._seen = path, seen

    def _refuse(self, path: str):
        self._seen.append(path)
        raise NotSensedRead(path)

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        self._refuse(f"{self._path}.{name}")

    def __getitem__(self, key):
        self._refuse(f"{self._path}[{key!r}]".replace("'", '"'))

    def get(self, key, default=None):
        self._refuse(f"{self._path}[{key!r}]".replace("'", '"'))


class _RobotState:
    """What a robot-mode φ receives: ``.sensors`` and nothing else."""

    def __init__(self, sensors: _SensorMap, seen: list):
        self.sensors = sensors
        self._seen = seen

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        if name in ("data", "info"):
            return _Refused(f"state.{name}", self._seen)
        self._seen.append(f"state.{name}")
        raise NotSensedRead(f"state.{name}")


class _SimBlock:
    """``state.sim`` while tracing: simulator-only, every read recorded and refused."""

    def __init__(self, seen: list):
        self._seen = seen

    def __getitem__(self, key):
        self._seen.append(f"[{key!r}]")
        raise KeyError(f"state.sim[{key!r}]")

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        self._seen.append(f".{name}")
        raise AttributeError(f"state.sim.{name}")

    def get(self, key, default=None):
        self._seen.append(f"[{key!r}]")
        raise KeyError(f"state.sim[{key!r}]")


def _batched(spec, b):
    import jax

    return jax.ShapeDtypeStruct((b,) + tuple(spec.shape), spec.dtype)


def _export(fn, specs, platform: str):
    """``vmap(fn)`` exported over a leading symbolic axis: a graph, no Python left in it."""
    import jax
    from jax import export

    b, = export.symbolic_shape("b")
    exp = export.export(jax.jit(jax.vmap(fn)), platforms=[platform])(
        *[_batched(s, b) for s in specs])
    return exp.serialize()


class _StateView:
    """How a program's flat array inputs become the state it reads: the task's own pytree
    (``treedef``) with PRNG keys rewrapped and, where the state has one, ``sim`` blocked."""

    def __init__(self, task: dict, seen: list):
        import jax

        self.leaves, self.treedef = jax.tree.flatten(task["state"])
        self.keys, self.impl, self.has_sim, self.seen = (task["key_leaves"], task["key_impl"],
                                                         task["has_sim"], seen)

    def __call__(self, flat):
        import jax

        flat = [jax.random.wrap_key_data(x, impl=self.impl) if k else x
                for x, k in zip(flat, self.keys)]
        state = jax.tree.unflatten(self.treedef, flat)
        return state._replace(sim=_SimBlock(self.seen)) if self.has_sim else state


class _Noting:
    """A state (or its ``data``/``info``) that notes each field read from it, however φ
    reaches it, and hands on the abstract value: what a robot-mode φ that reads the
    simulator would have read, to name every field in its refusal."""

    def __init__(self, inner, path: str, seen: list):
        self._inner, self._path, self._seen = inner, path, seen

    def _note(self, text: str, value):
        if text not in self._seen:
            self._seen.append(text)
        if self._path == "state" and text in ("state.data", "state.info"):
            return _Noting(value, text, self._seen)
        return value

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return self._note(f"{self._path}.{name}", getattr(self._inner, name))

    def __getitem__(self, key):
        return self._note(f'{self._path}["{key}"]', self._inner[key])

    def get(self, key, default=None):
        return self._note(f'{self._path}["{key}"]', self._inner.get(key, default))


def _simulator_reads(task: dict, fn) -> list[str]:
    """The simulator fields a robot-mode φ reads, traced on the full abstract state."""
    import jax

    view, seen = _StateView(task, []), []
    try:
        jax.eval_shape(lambda *xs: fn(_Noting(view(list(xs)), "state", seen)), *view.leaves)
    except Exception:  # what it read before it failed is what we want to know
        pass
    return [s for s in seen if s not in ("state.data", "state.info")]


def _sim_message(what: str, seen: list) -> str:
    return (f"{what} reads state.sim{seen[0]}, which exists only inside the simulator; read "
            "state.data and state.info, the fields a robot and a recorded bag also have")


def _robot_message(task: dict, field: str, sensor: bool) -> str:
    sensors = ", ".join(f"{n} {tuple(s.shape)}" for n, s in task["sensors"].items())
    why = ("which is not a sensor of this robot" if sensor
           else "simulator state that the robot does not sense")
    return (f"get_observation(state) reads {field}, {why}. In robot mode φ reads only "
            f"state.sensors[name], the robot's sensors: {sensors}. The "
            "reward may read the full simulator state; φ is what runs on the robot.")


def _trace_observation(task: dict, source: str, what: str, robot: bool, gate: bool = True):
    """(graph bytes, obs_dim, notes) of one φ program."""
    import jax

    from limen.safety import program

    fn = program.load_function(source, what, program.OBS_FN, task["constants"], gate)
    seen, asked = [], []
    if robot:
        names = sorted(task["sensors"])
        specs = [task["sensors"][n] for n in names]

        def flat_fn(*xs):
            return fn(_RobotState(_SensorMap(dict(zip(names, xs)), asked), seen))
    else:
        view = _StateView(task, seen)
        specs = view.leaves

        def flat_fn(*xs):
            return fn(view(list(xs)))

    label = "get_observation(state)"
    try:
        obs = jax.eval_shape(flat_fn, *specs)
    except Exception as e:
        obs = e
    unknown = [k for k in asked if k not in task.get("sensors", {})]
    if robot and (unknown or seen):
        field = (f"state.sensors[{unknown[0]!r}]" if unknown
                 else ", ".join(_simulator_reads(task, fn)) or seen[0])
        raise program.Rejected("sensors", _robot_message(task, field, bool(unknown)))
    if seen:
        raise program.Rejected("shape", _sim_message(label, seen))
    if isinstance(obs, Exception):
        raise program._explain_trace_error(obs, label) from None
    notes = program.observation_shape_notes(obs)
    blob = _export(lambda *xs: flat_fn(*xs).astype("float32"), specs, task["platform"])
    return blob, int(obs.shape[0]), notes


def _trace_reward(task: dict, source: str, gate: bool = True):
    import jax
    import jax.numpy as jnp

    from limen.safety import program

    fn = program.load_function(source, "reward", program.REWARD_FN, task["constants"], gate)
    seen = []
    view = _StateView(task, seen)
    n = len(view.leaves)

    def flat_fn(*xs):
        return jnp.reshape(fn(view(list(xs[:n])), xs[n], view(list(xs[n + 1:]))),
                           ()).astype(jnp.float32)

    label = "compute_reward(state, action, next_state)"
    specs = [*view.leaves, task["action"], *view.leaves]
    try:
        rew = jax.eval_shape(lambda *xs: fn(view(list(xs[:n])), xs[n], view(list(xs[n + 1:]))),
                             *specs)
    except Exception as e:
        rew = e
    if seen:
        raise program.Rejected("shape", _sim_message(label, seen))
    if isinstance(rew, Exception):
        raise program._explain_trace_error(rew, label) from None
    program.check_reward_shape(rew)
    return _export(flat_fn, specs, task["platform"])


def trace(task: dict, candidate: dict) -> tuple[dict, dict]:
    """(header, graphs) for one candidate; a rejection is a header, not an exception."""
    from limen.safety import program

    iface = program.Interface(candidate["observation"], candidate["reward"])
    graphs, header = {}, {"ok": True, "notes": []}
    gate = candidate.get("gate", True) is not False
    try:
        if gate:
            program.check_static(iface)
        robot = task.get("sensors") is not None
        graphs["observation"], header["obs_dim"], header["notes"] = _trace_observation(
            task, iface.observation, "observation", robot, gate)
        if task.get("privileged"):  # robot mode's critic: the task's sim default, full state
            graphs["privileged"], header["privileged_dim"], _ = _trace_observation(
                task, task["privileged"], "observation", False)
        graphs["reward"] = _trace_reward(task, iface.reward, gate)
    except program.Rejected as e:
        return {"ok": False, "stage": e.stage, "error": e.message}, {}
    except MemoryError:
        return {"ok": False, "stage": "load", "kind": "memory",
                "error": f"used more than {task.get('memory_mb')} MB of memory while tracing "
                         "and was stopped"}, {}
    except Exception as e:  # the candidate's failure, told as data
        return {"ok": False, "stage": "load", "error": f"{type(e).__name__}: {e}"[:2000]}, {}
    header["graphs"] = list(graphs)
    return header, graphs


def _warm() -> None:
    """What every trace needs, paid before the candidate arrives: JAX's CPU client and
    the export machinery."""
    import jax
    import jax.numpy as jnp

    _export(lambda x: jnp.sin(x) * 2, [jax.ShapeDtypeStruct((3,), jnp.float32)], "cpu")


def main() -> None:
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a print that slips past the checks lands in the log, not the reply
    stdin = os.fdopen(os.dup(0), "rb")
    import jax  # noqa: F401  (imports before the seal: they read files, start threads)

    from limen.safety import program, wall  # noqa: F401

    _warm()
    task = pickle.loads(read_frame(stdin))  # the trusted side's, before any candidate
    for name in task.get("preload", []):
        __import__(name)
    memory_mb = int(task.get("memory_mb", 4096))
    missing = wall.seal(memory_mb) if task.get("seal", True) else ["seal off"]
    candidate = json.loads(read_frame(stdin, 4 << 20))
    header, graphs = trace(task, candidate)
    header["unsealed"] = missing
    out.write(REPLY_MARK)
    write_frame(out, json.dumps(header).encode())
    for name in header.get("graphs", []):
        write_frame(out, graphs[name])
    out.close()
    os._exit(0)


if __name__ == "__main__":
    try:
        main()
    except BaseException as e:  # noqa: BLE001
        sys.stderr.write(f"tracer: {type(e).__name__}: {e}\n")
        os._exit(3)
