"""Robot-side φ: an exported interface applied to raw state, live (``phi`` node) or offline
(``limen score``). Needs the task's ``state_from_raw`` hook (and ``success_from_raw``
to score); a task without them says so instead of guessing."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from limen.rosio.bags import task_raw_fields


def _hook(task, name: str):
    fn = getattr(task, name, None)
    if fn is None:
        raise NotImplementedError(f"task {task.name} has no {name} hook: it cannot be "
                                  "used from raw ROS state yet")
    return fn


def load_interface(path, task):
    """(phi_fn(raw_step) -> float32 vector, reward(raw, action, raw_next) -> float) of a
    .py exported by a run, checked and traced the way candidates are: φ and R are the
    graphs of its tracing process (limen/safety/graphs.py), no Python of the file runs here."""
    import jax

    text = Path(path).read_text()
    phi_fn = _observation_fn(text, task)
    reward = _traced(text, task, reward_required=True).compute_reward
    to_state = _hook(task, "state_from_raw")
    obs_j = jax.jit(lambda raw: phi_fn(to_state(raw)))
    rew_j = jax.jit(lambda raw, a, nxt: reward(to_state(raw), a, to_state(nxt)))
    return (lambda raw: np.asarray(obs_j(raw), np.float32).reshape(-1),
            lambda raw, a, nxt: float(rew_j(raw, a, nxt)), obs_j, rew_j)


_TRACED: dict = {}  # (sha1 of the file, id(task)) -> (task, its Checked)


_NO_REWARD = ("\n\ndef compute_reward(state, action, next_state):  # φ alone deployed\n"
              "    return 0.0\n")


def _traced(text: str, task, reward_required: bool = False):
    """The interface in ``text`` traced for ``task`` in a walled process (once per file
    and task); a rejection raises :class:`Rejected` as for a candidate. A file of φ alone
    (what a robot runs) is traced with a zero reward unless ``reward_required``."""
    import ast
    import hashlib

    from limen.safety.graphs import abstract_transitions, traced_interface
    from limen.safety.program import REWARD_FN, Interface

    key = (hashlib.sha1(text.encode()).hexdigest(), id(task), reward_required)
    if key not in _TRACED:
        reward = text
        try:
            has_reward = any(isinstance(n, ast.FunctionDef) and n.name == REWARD_FN
                             for n in ast.parse(text).body)
        except SyntaxError:
            has_reward = True  # the trace says what is wrong with it
        if not has_reward and not reward_required:
            reward = _NO_REWARD
        _TRACED[key] = (task, traced_interface(task, Interface(text, reward),
                                               abstract_transitions(task)))
    return _TRACED[key][1]


def _observation_fn(text: str, task):
    """φ as a float32 vector of a state, or in robot mode of a :class:`Sensed`."""
    import jax.numpy as jnp

    from limen.core.mode import Sensed

    checked = _traced(text, task)

    def phi_fn(x):
        fn = checked.reads if isinstance(x, Sensed) else checked.get_observation
        return jnp.asarray(fn(x), jnp.float32).reshape(-1)

    return phi_fn


class FrameLayout:
    """Where each raw field sits in a frame's flat buffers, one buffer per dtype: φ is
    compiled for those few buffers, so a call converts 1-2 arrays, not one per field."""

    def __init__(self, fields: dict):
        self.fields = fields  # name -> (shape, dtype)
        self.dtypes: list[np.dtype] = []
        self.slots: dict[str, tuple[int, int, int, tuple]] = {}
        sizes: list[int] = []
        for name, (shape, dtype) in fields.items():
            dtype = np.dtype(dtype)
            if dtype not in self.dtypes:
                self.dtypes.append(dtype)
                sizes.append(0)
            g = self.dtypes.index(dtype)
            n = math.prod(shape)
            self.slots[name] = (g, sizes[g], sizes[g] + n, tuple(shape))
            sizes[g] += n
        self.sizes = sizes

    def new(self) -> list[np.ndarray]:
        return [np.empty(n, d) for n, d in zip(self.sizes, self.dtypes)]

    def unpack(self, buffers) -> dict:
        """name -> array view (NumPy or traced JAX alike)."""
        return {k: buffers[g][a:b].reshape(shape) for k, (g, a, b, shape) in self.slots.items()}

    def pack(self, raw: dict) -> list[np.ndarray]:
        bufs = self.new()
        for k, (g, a, b, _) in self.slots.items():
            bufs[g][a:b] = np.asarray(raw[k]).reshape(-1)
        return bufs


class FramePhi:
    """φ of an exported interface compiled ahead of time for one frame's buffers
    (``jax.jit(...).lower(...).compile()``): no tracing or dispatch decisions per call,
    and a frame of another shape or dtype is an error, never a silent recompile."""

    def __init__(self, path, task, layout: FrameLayout | None = None):
        import jax

        text = Path(path).read_text()
        self.layout = layout or FrameLayout(task_raw_fields(task))
        phi_fn, to_state = _observation_fn(text, task), _hook(task, "state_from_raw")
        unpack = self.layout.unpack
        specs = [jax.ShapeDtypeStruct((n,), d) for n, d in zip(self.layout.sizes,
                                                                self.layout.dtypes)]
        self.compiled = jax.jit(lambda *b: phi_fn(to_state(unpack(b)))).lower(*specs).compile()
        self.obs_dim = int(self.compiled.out_info.shape[0])

    def __call__(self, buffers) -> np.ndarray:
        return np.asarray(self.compiled(*buffers))

    def raw(self, raw: dict) -> np.ndarray:
        """φ of a raw dict (field -> array), packed first."""
        return self(self.layout.pack(raw))


class Frame(Mapping):
    """One assembled frame: its buffers (what :class:`FramePhi` takes), its stamp, and
    the fields by name as views."""

    def __init__(self, layout: FrameLayout, buffers, stamp):
        self.layout, self.buffers, self.stamp = layout, buffers, stamp

    def __getitem__(self, name):
        g, a, b, shape = self.layout.slots[name]
        return self.buffers[g][a:b].reshape(shape)

    def __iter__(self):
        return iter(self.layout.slots)

    def __len__(self):
        return len(self.layout.slots)


class _Pending:
    __slots__ = ("buffers", "times")

    def __init__(self, buffers):
        self.buffers, self.times = buffers, {}


class FrameAssembler:
    """Collects one message per raw field into a frame; checks each one.

    Stamped messages (``stamp`` given) are assembled by stamp, so a frame never mixes
    two steps: a frame is emitted when every field of one stamp has arrived; older
    unfinished stamps are then dropped (``incomplete``) and a message for a stamp at or
    before the last emitted frame's is dropped (``late``). Unstamped messages are
    assembled by arrival. Either way a message with the wrong number of values or a
    NaN/inf is dropped, and fields that wait longer than ``max_skew_s`` for the rest
    of their frame are dropped as stale. ``counts`` says how many of each.
    """

    MAX_PENDING = 32  # stamps in flight (topics may lag one another); more push out the oldest
    CLOCK_RESET_NS = 10**9

    def __init__(self, fields: dict, max_skew_s: float = 0.5):
        self.fields = fields  # name -> (shape, dtype)
        self.layout = FrameLayout(fields)
        self.n_fields = len(fields)
        self.max_skew_s = max_skew_s
        self.pending: dict = {}  # stamp (or None) -> _Pending
        self.last_stamp = None
        self.next_expiry = math.inf  # no field waits past this (monotonic s)
        self.counts = {"frames": 0, "bad_length": 0, "nonfinite": 0, "stale": 0,
                       "superseded": 0, "unknown": 0, "late": 0, "incomplete": 0,
                       "clock_reset": 0}

    def add(self, name: str, values, now: float, stamp: int | None = None):
        """Returns (Frame or None, why something was dropped or None)."""
        slot = self.layout.slots.get(name)
        if slot is None:
            self.counts["unknown"] += 1
            return None, "unknown"
        g, a, b, _ = slot
        v = np.asarray(values)
        if v.size != b - a:
            self.counts["bad_length"] += 1
            return None, f"{name}: {v.size} values, expected {b - a}"
        if v.dtype.kind == "f" and not np.isfinite(v).all():
            self.counts["nonfinite"] += 1
            return None, f"{name}: NaN or inf"
        if self.late(stamp):
            return None, f"{name}: late (stamp {stamp}, last frame {self.last_stamp})"
        pending = self.pending
        p = pending.get(stamp)
        if p is None:
            if len(pending) >= self.MAX_PENDING:
                del pending[next(iter(pending))]
                self.counts["incomplete"] += 1
            p = pending[stamp] = _Pending(self.layout.new())
        times = p.times
        if name in times:
            self.counts["superseded"] += 1  # a field's earlier message never made a frame
        p.buffers[g][a:b] = v.reshape(-1)
        times[name] = now
        why = None
        if now > self.next_expiry:  # may name fields of other frames: this one can still finish
            why = self._expire(now)
        else:
            self.next_expiry = min(self.next_expiry, now + self.max_skew_s)
        if len(times) < self.n_fields:
            return None, why
        del pending[stamp]
        if stamp is not None:
            self.last_stamp = stamp
            for s in [s for s in pending if s is not None and s < stamp]:
                del pending[s]
                self.counts["incomplete"] += 1
        if not pending:
            self.next_expiry = math.inf
        self.counts["frames"] += 1
        return Frame(self.layout, p.buffers, stamp), why

    def add_frame(self, buffers, stamp: int):
        """A whole frame that came as one message (``limen.rosio.raw_frame``), held to the same
        order as assembled ones. Returns (Frame or None, why it was dropped or None)."""
        if self.late(stamp):
            return None, f"raw_frame: late (stamp {stamp}, last frame {self.last_stamp})"
        self.last_stamp = stamp
        self.counts["frames"] += 1
        return Frame(self.layout, buffers, stamp), None

    def late(self, stamp) -> bool:
        """Is ``stamp`` at or before the last frame's (counted)? A stamp more than
        ``CLOCK_RESET_NS`` before it means the publisher's clock restarted (a new run, sim
        time from 0): counted as ``clock_reset``, and assembly starts over."""
        last = self.last_stamp
        if stamp is None or last is None or stamp > last:
            return False
        if last - stamp > self.CLOCK_RESET_NS:
            self.counts["clock_reset"] += 1
            self.last_stamp = None
            self.pending = {k: p for k, p in self.pending.items() if k is None}
            return False
        self.counts["late"] += 1
        return True

    def _expire(self, now: float) -> str | None:
        stale, oldest = [], math.inf
        for key, p in list(self.pending.items()):
            old = [k for k, t in p.times.items() if now - t > self.max_skew_s]
            for k in old:
                del p.times[k]
            stale += old
            if not p.times:
                del self.pending[key]
            else:
                oldest = min(oldest, *p.times.values())
        self.next_expiry = oldest + self.max_skew_s
        if not stale:
            return None
        self.counts["stale"] += len(stale)
        return f"stale: {', '.join(stale)}"


def score(bag, interface_path, task_name: str | None = None) -> dict:
    """Recompute φ, R and success from a bag's recorded raw state."""
    import jax

    from limen.rosio.bags import read_bag
    from limen.core.task import load_task

    traj = read_bag(bag)
    robot = traj.sensed is not None  # φ read the robot's messages, R the privileged state
    task = load_task(task_name or traj.meta["task"], "robot" if robot else "sim")
    _, _, obs_j, rew_j = load_interface(interface_path, task)
    names = list(task_raw_fields(task))
    raw = {k: traj.raw[k] for k in names}
    act = traj.action
    T = traj.steps
    # T+1 raw rows: every reward can be recomputed; T rows (older bags): all but the last.
    n = T if len(next(iter(raw.values()))) > T else max(T - 1, 0)
    if robot:
        from limen.core.mode import Sensed
        phi_fn = _observation_fn(Path(interface_path).read_text(), task)
        phi = jax.jit(lambda s: phi_fn(Sensed(s)))
        obs = np.asarray(jax.vmap(phi)({k: v[:T] for k, v in traj.sensed.items()}), np.float32)
    else:
        obs = np.asarray(jax.vmap(obs_j)({k: v[:T] for k, v in raw.items()}), np.float32)
    if n:
        cur = {k: v[:n] for k, v in raw.items()}
        nxt = {k: v[1:n + 1] for k, v in raw.items()}
        rew = np.asarray(jax.vmap(rew_j)(cur, act[:n], nxt), np.float32)
    else:
        rew = np.zeros(0, np.float32)
    success = bool(_hook(task, "success_from_raw")({**raw, "action": act}))
    recorded = traj.meta.get("success") == "true"
    out = {"bag": str(bag), "task": task.name, "candidate": traj.meta.get("candidate"),
           "observe": task.observe, "steps": T, "obs_dim": int(obs.shape[1]),
           "obs_max_abs_diff": float(np.max(np.abs(obs - traj.obs))) if T else 0.0,
           "reward_max_abs_diff": float(np.max(np.abs(rew - traj.reward[:n]))) if n else 0.0,
           "success": success, "recorded_success": recorded,
           "return": float(rew.sum())}
    out["match"] = (success == recorded and out["obs_max_abs_diff"] < 1e-5
                    and out["reward_max_abs_diff"] < 1e-5)
    return out


def refuse_unsensed(text: str, task) -> None:
    """Raise ValueError where a φ reads anything but the task's sensors: an interface
    evolved in sim mode that reads simulator state cannot run on the robot's messages.
    The φ is traced in robot mode, behind the wall, as a robot-mode candidate is."""
    from limen.core.mode import observe_task
    from limen.safety.program import Rejected

    try:
        _traced(text, observe_task(task, "robot"))
    except Rejected as e:
        if e.stage != "sensors":
            raise ValueError(f"this interface cannot run on the robot: {e}") from None
        raise ValueError(e.message.replace("get_observation(state)",
                                           "this interface's get_observation(state)", 1) +
                         " It was evolved in sim mode (limen evolve --observe sim); evolve it "
                         "with --observe robot to deploy it here.") from None


class SensedPhi:
    """A robot-mode φ compiled ahead of time over one frame of sensor readings: the
    message-carried sensors in ``layout``'s buffers (float64, as decoded), and the
    node-supplied ones (the last action sent) as one more array."""

    def __init__(self, path, task, layout: FrameLayout, node_supplied=()):
        import jax
        import jax.numpy as jnp

        from limen.core.mode import Sensed

        from limen.core.mode import observe_task

        text = Path(path).read_text()
        refuse_unsensed(text, task)
        phi_fn, unpack = _observation_fn(text, observe_task(task, "robot")), layout.unpack
        names, self.layout = tuple(node_supplied), layout
        self.n_action = task.action_dim or 1

        def phi(last_action, *buffers):
            values = {n: v.astype(jnp.float32) for n, v in unpack(buffers).items()}
            values.update({n: last_action for n in names})
            return phi_fn(Sensed({n: values[n] for n in task.sensors}))

        specs = [jax.ShapeDtypeStruct((n,), d) for n, d in zip(layout.sizes, layout.dtypes)]
        act = jax.ShapeDtypeStruct((self.n_action,), jnp.float32)
        self.compiled = jax.jit(phi).lower(act, *specs).compile()
        self.obs_dim = int(self.compiled.out_info.shape[0])

    def __call__(self, buffers, last_action) -> np.ndarray:
        return np.asarray(self.compiled(last_action, *buffers))
