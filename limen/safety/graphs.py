"""The trusted side of tracing: candidates come back as graphs, never as code.

:func:`traced_interface` hands one candidate's sources to a fresh tracing process behind
the OS wall (:mod:`limen.safety.tracer`, :mod:`limen.safety.wall`), reads back its JSON
header and serialized ``jax.export`` graphs, and refuses a graph whose inputs are not
the task's abstract state (or, for a robot-mode φ, the sensors alone), whose outputs are
not an observation vector or a scalar reward, that has effects, runs on another platform
or calls anything outside a short allowlist of custom calls (no host callback, no
infeed, outfeed, send or recv). What it returns calls the graphs: the process that
trains and scores runs no candidate Python, so nothing a candidate does can reach the
trainer, the scoring code, later candidates or the compile cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import re
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from jax import export

from limen.safety import wall
from limen.safety.program import Checked, Interface, Rejected, reward_node_count
from limen.safety.tracer import MAX_FRAME, REPLY_MARK, write_frame

# A worker sets both from its own limits (limen/safety/sandbox.py).
TRACE_SECONDS = float(os.environ.get("LIMEN_TRACE_SECONDS", 300))
TRACE_MEMORY_MB = int(os.environ.get("LIMEN_TRACE_MEMORY_MB", 4096))
MAX_REPLY = 3 * MAX_FRAME
STAGES = {"syntax", "policy", "load", "shape", "jit", "finite", "sensors"}
ALLOWED_CUSTOM_CALLS = {"shape_assertion", "Sharding", "SPMDFullToShardShape",
                        "SPMDShardToFullShape", "cu_threefry2x32", "cu_threefry2x32_ffi",
                        "annotate_device_placement"}
ALLOWED_CUSTOM_PREFIXES = ("lapack_", "cusolver_", "hipsolver_", "cublas_", "hipblas_",
                           "cu_lu_pivots", "hip_lu_pivots", "ducc_fft")
DENIED_OPS = ("stablehlo.infeed", "stablehlo.outfeed", "stablehlo.send", "stablehlo.recv",
              "mhlo.infeed", "mhlo.outfeed", "mhlo.send", "mhlo.recv")


class Contained(Exception):
    """The tracing process was stopped at a limit: ``kind`` is "memory", "timeout" or
    "crash", as a sandboxed job's failure is."""

    def __init__(self, kind: str, error: str):
        super().__init__(error)
        self.kind, self.error = kind, error


# ---------------------------------------------------------------- the task's inputs


def _visible(state):
    """What interfaces read of a state: all of it, less ``sim`` (simulator-only)."""
    if "sim" in getattr(state, "_fields", ()):
        return state._replace(sim=None)
    return state


def _is_key(x) -> bool:
    import jax

    return jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _plain(spec):
    """A state leaf as exported graphs take it: a PRNG key as its raw key data."""
    import jax

    if _is_key(spec):
        return jax.eval_shape(jax.random.key_data, spec)
    return jax.ShapeDtypeStruct(spec.shape, jax.dtypes.canonicalize_dtype(spec.dtype))


@dataclass
class Inputs:
    """One task's abstract inputs, and the pickle a tracer gets of them."""

    state: object  # the visible state, a pytree of ShapeDtypeStruct (keys as key data)
    treedef: object
    specs: list
    keys: list
    action: object
    sensors: dict | None
    platform: str
    payload: bytes

    def flat(self, state) -> list:
        import jax

        leaves, treedef = jax.tree.flatten(_visible(state))
        if treedef != self.treedef:
            raise ValueError(f"a state of another structure than the task's: {treedef}")
        return [jax.random.key_data(x) if k else x for x, k in zip(leaves, self.keys)]


_INPUTS: dict = {}  # (id(task), id(states)) -> (task, states, Inputs)
_ABSTRACT: dict = {}  # id(task) -> (task, its abstract transitions)


def abstract_transitions(task):
    """``(states, actions, None)`` as :func:`task_inputs` reads them, batched by one, from
    ``jax.eval_shape`` of a reset and a step: nothing is compiled or run."""
    import jax
    import jax.numpy as jnp

    if id(task) not in _ABSTRACT:
        if task.discrete:
            action = jax.ShapeDtypeStruct((), jnp.int32)
        else:
            action = jax.ShapeDtypeStruct((task.action_dim,), jnp.float32)
        one = jax.eval_shape(lambda k, a: task.step(k, task.reset(k), a).state,
                             jax.random.key(0), action)
        batch = lambda s: jax.ShapeDtypeStruct((1,) + tuple(s.shape), s.dtype)  # noqa: E731
        _ABSTRACT[id(task)] = (task, (jax.tree.map(batch, one), batch(action), None))
    return _ABSTRACT[id(task)][1]


def task_inputs(task, states, actions) -> Inputs:
    """The abstract inputs of ``task``'s programs, from a batch of its real states."""
    import jax

    key = (id(task), id(states))
    if key in _INPUTS:
        return _INPUTS[key][2]
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), states)
    leaves, treedef = jax.tree.flatten(_visible(one))
    keys = [_is_key(x) for x in leaves]
    specs = [_plain(x) for x in leaves]
    visible = jax.tree.unflatten(treedef, specs)
    action = _plain(jax.ShapeDtypeStruct(actions.shape[1:], actions.dtype))
    sensors = None
    if task.sense is not None:
        sensed = jax.eval_shape(task.sense, one)
        sensors = {n: _plain(s) for n, s in sensed.sensors.items()}
    platform = export_platform()
    payload = pickle.dumps({
        "state": visible, "key_leaves": keys, "key_impl": str(jax.config.jax_default_prng_impl),
        "has_sim": "sim" in getattr(one, "_fields", ()), "action": action, "sensors": sensors,
        "constants": {k: _portable(v) for k, v in task.constants.items()},
        "privileged": task.privileged_observation if task.sense is not None else None,
        "platform": platform, "memory_mb": TRACE_MEMORY_MB})
    inputs = Inputs(visible, treedef, specs, keys, action, sensors, platform, payload)
    if len(_INPUTS) >= 8:
        _INPUTS.pop(next(iter(_INPUTS)))
    _INPUTS[key] = (task, states, inputs)
    return inputs


def export_platform() -> str:
    """The platform name ``jax.export`` lowers for: the default device's, with ``gpu``
    (what JAX calls both) said as ``cuda`` or ``rocm``."""
    import jax

    device = jax.devices()[0]
    if device.platform != "gpu":
        return device.platform
    version = str(getattr(device.client, "platform_version", "")).lower()
    return "rocm" if "rocm" in version or "hip" in version else "cuda"


def _portable(value):
    import numpy as np

    return value if isinstance(value, (bool, int, float, str)) else np.asarray(value)


# ---------------------------------------------------------------- the tracing process


class Tracer:
    """One tracing process, started behind the wall with the task's inputs and warming up
    while it waits for its one candidate."""

    def __init__(self, payload: bytes):
        walled = wall.require()
        _, nobody, _ = wall.status() if walled else (False, False, "")
        argv = [sys.executable, "-s", "-m", "limen.safety.tracer"]
        argv, env, who = wall.command(argv, walled, nobody)
        self.walled = walled
        self.log = tempfile.TemporaryFile(prefix="limen-tracer-")
        self.proc = subprocess.Popen(argv, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.log, close_fds=True, start_new_session=True,
                                     **who)
        self._reply = bytearray()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        try:
            write_frame(self.proc.stdin, payload)
        except (BrokenPipeError, OSError):
            pass

    def _read(self) -> None:
        while len(self._reply) <= MAX_REPLY:
            chunk = self.proc.stdout.read1(1 << 20)
            if not chunk:
                return
            self._reply += chunk
        self.kill()  # more than any honest reply

    def kill(self) -> None:
        try:
            self.proc.kill()
        except OSError:
            pass

    def trace(self, candidate: dict, seconds: float = TRACE_SECONDS) -> tuple[dict, dict, bytes]:
        """(header, graphs, the reply's bytes) of this process's one candidate."""
        try:
            write_frame(self.proc.stdin, json.dumps(candidate).encode())
            self.proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        self._reader.join(seconds)
        if self._reader.is_alive():
            self.kill()
            self._reader.join(5)
            return _failed(f"ran longer than {seconds:.0f} s while tracing and was stopped",
                           "timeout"), {}, b""
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.kill()
        reply = bytes(self._reply)
        if self.proc.returncode != 0 and not reply:
            return _failed(f"the tracing process ended with status {self.proc.returncode}: "
                           f"{self._log_tail()}", "crash"), {}, b""
        return (*parse_reply(reply), reply)

    def _log_tail(self, n: int = 600) -> str:
        try:
            self.log.seek(0, 2)
            size = self.log.tell()
            self.log.seek(max(0, size - n))
            return self.log.read().decode(errors="replace").strip()
        except (OSError, ValueError):
            return ""


def _failed(error: str, kind: str = "") -> dict:
    return {"ok": False, "stage": "load", "error": error, "kind": kind}


def parse_reply(reply: bytes) -> tuple[dict, dict]:
    """(header, graphs) of a tracer's reply, read as data: the last ``REPLY_MARK`` after
    which one JSON header and exactly the frames it names follow. Bytes a candidate wrote
    on the channel while it ran come before the tracer's own reply, so they are skipped;
    a reply that does not parse is a failed candidate, never an exception."""
    if not reply:
        return _failed("the tracing process sent nothing back", "reply"), {}
    at = reply.rfind(REPLY_MARK)
    why = "the tracing process's reply has no reply mark"
    while at >= 0:
        found, why = _parse_at(reply, at + len(REPLY_MARK))
        if found is not None:
            return found
        at = reply.rfind(REPLY_MARK, 0, at)
    return _failed(why, "reply"), {}


def _parse_at(reply: bytes, at: int):
    """((header, graphs), "") of the reply starting at ``at``, or (None, why not)."""
    frames = []
    while at < len(reply):
        n = int.from_bytes(reply[at:at + 4], "little")
        if at + 4 > len(reply) or at + 4 + n > len(reply):
            return None, "the tracing process's reply was cut short"
        frames.append(reply[at + 4:at + 4 + n])
        at += 4 + n
    try:
        header = json.loads(frames[0])
        assert isinstance(header, dict)
    except (ValueError, AssertionError, UnicodeDecodeError, IndexError):
        return None, "the tracing process's reply is not a JSON header"
    if not header.get("ok"):
        stage = header.get("stage") if header.get("stage") in STAGES else "load"
        kind = "memory" if header.get("kind") == "memory" else ""
        return ({"ok": False, "stage": stage, "error": str(header.get("error"))[:2000],
                 "kind": kind}, {}), ""
    names = header.get("graphs")
    if (not isinstance(names, list) or len(names) != len(frames) - 1
            or not set(names) <= {"observation", "reward", "privileged"}):
        return None, "the tracing process's reply names other graphs than it sent"
    notes = header.get("notes") if isinstance(header.get("notes"), list) else []
    return ({"ok": True, "notes": [str(n)[:500] for n in notes[:10]]},
            dict(zip(names, frames[1:]))), ""


_SPARES: dict = {}  # sha1 of a task's payload -> a warm Tracer for it


def trace_cache_dir() -> Path:
    """Where replies of finished traces are kept (``LIMEN_TRACE_CACHE``, ``off`` for none;
    else beside the XLA cache): a candidate traced before, by any process, needs no tracing process. Only
    workers write it, as they write the XLA cache; a reply read back is checked as a
    fresh one is, so a damaged file fails its candidate and nothing else."""
    if os.environ.get("LIMEN_TRACE_CACHE"):
        return Path(os.environ["LIMEN_TRACE_CACHE"])
    xla = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if xla:
        return Path(xla.rstrip("/") + "-traces")
    from limen.core.task import compile_cache_dir
    return compile_cache_dir().parent / "traces"


@lru_cache(maxsize=1)
def _code_version() -> str:
    """The tracing code's own hash: a change to the gate or the tracer traces anew."""
    import jax

    here = Path(__file__).parent
    digest = hashlib.sha256(jax.__version__.encode())
    for name in ("tracer.py", "program.py", "module_refs.py", "graphs.py"):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()


def _cached_reply(key: str) -> bytes | None:
    try:
        return (trace_cache_dir() / f"{key}.reply").read_bytes()
    except OSError:
        return None


def _keep_reply(key: str, reply: bytes) -> None:
    folder = trace_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        part = folder / f"{key}.{os.getpid()}.part"
        part.write_bytes(reply)
        part.replace(folder / f"{key}.reply")  # whole or not at all
    except OSError:
        pass  # a cache that cannot be written costs a trace next time, nothing else


def run_tracer(payload: bytes, candidate: dict) -> tuple[dict, dict]:
    """Trace one candidate in a fresh process (a spare warmed for this task if there is
    one), or read the reply of the same trace from the cache. ``LIMEN_TRACER_SPARE=1``
    (an evolution's workers) starts the next process at once, so its start-up overlaps
    this candidate's training."""
    ask = json.dumps(candidate, sort_keys=True).encode()
    cache_key = hashlib.sha256(_code_version().encode() + payload + b"\0" + ask).hexdigest()
    keep = os.environ.get("LIMEN_TRACE_CACHE") != "off"
    cached = _cached_reply(cache_key) if keep else None
    if cached is not None:
        header, found = parse_reply(cached)
        if not header.get("kind"):  # else a damaged file: traced anew
            return header, found
    header, found, reply = _trace_fresh(payload, candidate)
    if keep and not header.get("kind"):  # a rejection is as lasting as a success
        _keep_reply(cache_key, reply)
    return header, found


def _trace_fresh(payload: bytes, candidate: dict):
    key = hashlib.sha1(payload).hexdigest()
    tracer = _SPARES.pop(key, None)
    if tracer is None or tracer.proc.poll() is not None:
        tracer = Tracer(payload)
    if os.environ.get("LIMEN_TRACER_SPARE") == "1":
        _SPARES[key] = Tracer(payload)
    return tracer.trace(candidate)


def prestart_tracer(task, transitions) -> None:
    """Start the spare tracing process of ``task`` now (``LIMEN_TRACER_SPARE=1`` only)."""
    if os.environ.get("LIMEN_TRACER_SPARE") != "1":
        return
    payload = task_inputs(task, transitions[0], transitions[1]).payload
    key = hashlib.sha1(payload).hexdigest()
    if key not in _SPARES:
        _SPARES[key] = Tracer(payload)


# ---------------------------------------------------------------- graphs in


def _custom_calls(text: str) -> set[str]:
    return set(re.findall(r"custom_call\s*@\s*\"?([\w.$-]+)", text)) | set(
        re.findall(r"call_target_name\s*=\s*\"([^\"]+)\"", text))


def load_graph(blob: bytes, specs: list, what: str, platform: str, out_rank: int):
    """A serialized graph, refused unless it is a function of ``specs`` (batched on a
    symbolic leading axis) to one float32 array of rank ``out_rank`` + 1."""

    def refuse(why: str):
        return Rejected("load", f"the traced {what} graph was refused: {why}")

    try:
        exp = export.deserialize(bytearray(blob))
    except Exception as e:  # noqa: BLE001  (the bytes are the candidate's)
        raise refuse(f"it does not deserialize ({type(e).__name__})") from None
    if tuple(exp.platforms) != (platform,) or exp.nr_devices != 1:
        raise refuse(f"it is for {exp.platforms} on {exp.nr_devices} devices")
    if exp.ordered_effects or exp.unordered_effects:
        raise refuse("it has side effects (callbacks or I/O)")
    shapes = [(tuple(str(d) for d in a.shape), str(a.dtype)) for a in exp.in_avals]
    want = [(("b",) + tuple(str(d) for d in s.shape), str(s.dtype)) for s in specs]
    if shapes != want:
        diff = next((f"{g} where {w}" for g, w in zip(shapes, want) if g != w),
                    f"{len(shapes)} inputs where {len(want)}")
        raise refuse(f"its inputs are not the task's ({diff})")
    outs = exp.out_avals
    if (len(outs) != 1 or str(outs[0].dtype) != "float32" or len(outs[0].shape) != out_rank + 1
            or str(outs[0].shape[0]) != "b"):
        raise refuse("its output is not one float32 value per input")
    why = refused_ops(exp.mlir_module())
    if why:
        raise refuse(why)
    return exp


def refused_ops(text: str) -> str:
    """Why a graph's StableHLO text is refused ("" when it is not): a custom call outside
    the allowlist (host callbacks are custom calls) or an op that talks to the host."""
    bad = sorted(c for c in _custom_calls(text) if c not in ALLOWED_CUSTOM_CALLS
                 and not c.startswith(ALLOWED_CUSTOM_PREFIXES))
    if bad:
        return f"it calls {', '.join(bad)}, outside the allowed custom calls"
    ops = [op for op in DENIED_OPS if op in text]
    return f"it uses {', '.join(ops)}" if ops else ""


def graph_function(exp):
    """``f(*xs)`` of one example calling ``exp`` (exported over a leading batch axis); under
    ``vmap``, however nested, the batch axes fold into that one axis."""
    import jax.numpy as jnp
    from jax.custom_batching import custom_vmap

    @custom_vmap
    def on_batch(*xs):
        return exp.call(*xs)

    @on_batch.def_vmap
    def _batched(axis_size, in_batched, *xs):
        xs = [x if b else jnp.broadcast_to(x, (axis_size,) + x.shape)
              for x, b in zip(xs, in_batched)]
        inner = xs[0].shape[1]
        out = on_batch(*[x.reshape((axis_size * inner,) + x.shape[2:]) for x in xs])
        return out.reshape((axis_size, inner) + out.shape[1:]), True

    def one(*xs):
        return on_batch(*[jnp.asarray(x)[None] for x in xs])[0]

    return one


def traced_interface(task, interface: Interface, transitions, gate: bool | None = None) -> Checked:
    """Stages syntax to shape, in a tracing process: a :class:`Checked` whose φ and R are
    the exported graphs (and ``privileged``, robot mode's critic φ, one too). ``gate``:
    the allowlist's early rejections, on unless ``LIMEN_GATE=off`` (the hostile tests
    turn it off to show that the wall alone holds)."""
    import jax.numpy as jnp

    if gate is None:
        gate = os.environ.get("LIMEN_GATE", "on") != "off"
    states, actions, _ = transitions
    inputs = task_inputs(task, states, actions)
    header, graphs = run_tracer(inputs.payload, {"observation": interface.observation,
                                                 "reward": interface.reward, "gate": gate})
    if not header["ok"]:
        if header.get("kind") in ("memory", "timeout", "crash"):
            raise Contained(header["kind"], header["error"])
        raise Rejected(header["stage"], header["error"])
    if "observation" not in graphs or "reward" not in graphs:
        raise Rejected("load", "the tracing process sent back no observation or reward graph")
    names = sorted(inputs.sensors) if inputs.sensors is not None else None
    obs_specs = [inputs.sensors[n] for n in names] if names else inputs.specs
    phi = load_graph(graphs["observation"], obs_specs, "observation", inputs.platform, 1)
    rew = load_graph(graphs["reward"], [*inputs.specs, inputs.action, *inputs.specs], "reward",
                     inputs.platform, 0)
    phi_f, rew_f = graph_function(phi), graph_function(rew)
    dtype = inputs.action.dtype

    def reward(state, action, next_state):
        return rew_f(*inputs.flat(state), jnp.asarray(action, dtype), *inputs.flat(next_state))

    def reads(sensed):
        return phi_f(*[sensed.sensors[n] for n in names])

    if names:
        def get_observation(state):
            return reads(task.sense(state))
    else:
        def get_observation(state):
            return phi_f(*inputs.flat(state))
    checked = Checked(get_observation, reward, int(phi.out_avals[0].shape[1]),
                      reward_node_count(interface.reward), list(header["notes"]),
                      task.sense, reads if names else None)
    if names and task.privileged_observation and "privileged" in graphs:
        priv = load_graph(graphs["privileged"], inputs.specs, "privileged observation",
                          inputs.platform, 1)
        priv_f = graph_function(priv)
        checked.privileged = (lambda state: priv_f(*inputs.flat(state)),
                              int(priv.out_avals[0].shape[1]))
    return checked
