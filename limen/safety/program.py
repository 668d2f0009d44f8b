"""Interface programs: untrusted source text in, checked JAX functions out.

An interface is two Python sources, one defining ``get_observation(state)`` and one
defining ``compute_reward(state, action, next_state)`` (they may be the same text).
Checking runs in stages, and every rejection names its stage and says what to change:

    syntax  -> policy -> load -> shape -> jit -> finite

``syntax`` and ``policy`` only read the source (safe anywhere). The later stages run
it, so they belong in a sandboxed worker (see ``limen.safety.sandbox``).
"""

from __future__ import annotations

import ast
import builtins
import math
from dataclasses import dataclass, field

from limen.core.interface import Interface  # noqa: F401 (checked here; plain data in core)
from limen.safety import module_refs

MAX_OBS_DIM = 512
MAX_SOURCE_CHARS = 100_000
MAX_AST_NODES = 20_000
OBS_FN, REWARD_FN = "get_observation", "compute_reward"

ALLOWED_IMPORTS = {"jax", "jax.numpy", "jax.lax", "jax.nn", "jax.random", "jax.scipy",
                   "jax.scipy.special", "math", "functools"}
DENIED_NAMES = {
    "open", "exec", "eval", "compile", "getattr", "setattr", "delattr", "hasattr", "globals",
    "locals", "vars", "dir", "__import__", "input", "breakpoint", "help", "exit", "quit",
    "memoryview", "type", "super", "object", "classmethod", "staticmethod", "property", "id",
    "bytearray", "bytes", "os", "sys", "subprocess", "socket", "shutil", "pathlib", "builtins",
}
# Denied APIs (files, callbacks, devices, JAX's settings) are judged by what a name
# refers to, in limen.safety.module_refs: `jnp.save` is denied, a list's `.extend` is not.
DENIED_NODES = {
    ast.Global: "`global` statements", ast.Nonlocal: "`nonlocal` statements",
    ast.ClassDef: "class definitions", ast.AsyncFunctionDef: "async functions",
    ast.Await: "`await`", ast.Yield: "generators (`yield`)", ast.YieldFrom: "generators",
    ast.With: "`with` blocks", ast.AsyncWith: "`async with`", ast.AsyncFor: "`async for`",
}

_SAFE_BUILTIN_NAMES = [
    "abs", "all", "any", "bool", "dict", "divmod", "enumerate", "filter", "float", "int",
    "isinstance", "len", "list", "map", "max", "min", "pow", "range", "reversed", "round",
    "set", "slice", "sorted", "str", "sum", "tuple", "zip", "True", "False", "None",
    "Exception", "ValueError", "TypeError", "IndexError", "KeyError", "ZeroDivisionError",
]


class Rejected(Exception):
    """A candidate failed a check. ``stage`` says which; the message says what to change."""

    def __init__(self, stage: str, message: str):
        super().__init__(f"[{stage}] {message}")
        self.stage = stage
        self.message = message


# ---------------------------------------------------------------- reading only


def parse(source: str, what: str) -> ast.Module:
    if not isinstance(source, str) or not source.strip():
        raise Rejected("syntax", f"the {what} program is empty")
    if len(source) > MAX_SOURCE_CHARS:
        raise Rejected("syntax", f"the {what} program has {len(source)} characters; "
                                 f"keep it under {MAX_SOURCE_CHARS}")
    try:
        tree = ast.parse(source)
    except SyntaxError as e:
        line = (e.text or "").strip()
        raise Rejected("syntax", f"{what} program, line {e.lineno}: {e.msg}"
                                 + (f" near `{line}`" if line else "")) from None
    return tree


def check_policy(tree: ast.Module, what: str, function: str) -> None:
    """Reject anything outside the small language interfaces are written in."""
    count = 0
    for node in ast.walk(tree):
        count += 1
        where = f"{what} program, line {getattr(node, 'lineno', '?')}"
        for kind, label in DENIED_NODES.items():
            if isinstance(node, kind):
                raise Rejected("policy", f"{where}: {label} are not allowed in interfaces")
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name not in ALLOWED_IMPORTS:
                    raise Rejected("policy", f"{where}: `import {alias.name}` is not allowed; "
                                             "use only jax, jax.numpy (as jnp) and math")
        elif isinstance(node, ast.ImportFrom):
            if node.level or node.module not in ALLOWED_IMPORTS:
                raise Rejected("policy", f"{where}: `from {node.module or '.'} import ...` is not "
                                         "allowed; use only jax, jax.numpy (as jnp) and math")
            for alias in node.names:
                if alias.name == "*" or alias.name.startswith("_"):
                    raise Rejected("policy", f"{where}: `from {node.module} import {alias.name}` "
                                             "is not allowed; import names one by one, no "
                                             "private ones")
        elif isinstance(node, ast.Name) and node.id in DENIED_NAMES:
            raise Rejected("policy", f"{where}: `{node.id}` is not available to interfaces "
                                     "(no files, processes, reflection or dynamic code)")
        elif isinstance(node, ast.Name) and node.id.startswith("__"):
            raise Rejected("policy", f"{where}: dunder names like `{node.id}` are not allowed")
        elif isinstance(node, ast.Attribute):
            if node.attr.startswith("_"):
                raise Rejected("policy", f"{where}: private or dunder attribute `.{node.attr}` "
                                         "is not allowed")
        elif isinstance(node, ast.FunctionDef) and node.name.startswith("__"):
            raise Rejected("policy", f"{where}: dunder function names are not allowed")
    if count > MAX_AST_NODES:
        raise Rejected("policy", f"the {what} program has {count} syntax nodes; keep it under "
                                 f"{MAX_AST_NODES}")
    found = module_refs.first_violation(tree, ALLOWED_IMPORTS)
    if found:
        raise Rejected("policy", f"{what} program, line {found[0]}: {found[1]}")
    if not any(isinstance(n, ast.FunctionDef) and n.name == function for n in tree.body):
        raise Rejected("load", f"the {what} program defines no top-level `def {function}(...)`")


def reward_node_count(source: str) -> int:
    """AST nodes of the ``compute_reward`` definition: the archive's second axis."""
    tree = ast.parse(source)
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == REWARD_FN:
            return sum(1 for _ in ast.walk(node))
    return 0


def check_static(interface: Interface) -> tuple[ast.Module, ast.Module]:
    """Syntax and policy for both programs, without running anything."""
    obs = parse(interface.observation, "observation")
    check_policy(obs, "observation", OBS_FN)
    rew = parse(interface.reward, "reward")
    check_policy(rew, "reward", REWARD_FN)
    return obs, rew


# ---------------------------------------------------------------- running


def _safe_import(name, globals=None, locals=None, fromlist=(), level=0):
    if level or name not in ALLOWED_IMPORTS:
        raise ImportError(f"import of {name!r} is not allowed in interfaces")
    module = builtins.__import__(name, globals, locals, fromlist, level)
    return module


def _safe_builtins() -> dict:
    safe = {name: getattr(builtins, name) for name in _SAFE_BUILTIN_NAMES}
    safe["__import__"] = _safe_import
    safe["print"] = lambda *args, **kwargs: None  # debugging prints go nowhere
    return safe


def load_function(source: str, what: str, function: str, constants: dict, gate: bool = True):
    """Execute a checked program in a fresh restricted namespace; return its function.
    ``gate=False`` skips the policy check (hostile tests of the wall do that)."""
    import jax
    import jax.numpy as jnp

    tree = parse(source, what)
    if gate:
        check_policy(tree, what, function)
    namespace = {"__builtins__": _safe_builtins(), "__name__": f"limen_{what}",
                 "jax": jax, "jnp": jnp, "math": math, **constants}
    try:
        exec(compile(tree, f"<{what} program>", "exec"), namespace)
    except MemoryError:
        raise  # the tracing process's limit, said as such (limen/safety/tracer.py)
    except Exception as e:
        raise Rejected("load", f"running the {what} program's top level failed: "
                               f"{type(e).__name__}: {e}") from None
    fn = namespace.get(function)
    if not callable(fn):
        raise Rejected("load", f"`{function}` in the {what} program is not a function")
    return fn


@dataclass
class Checked:
    """A loaded interface that passed every check."""

    get_observation: object
    compute_reward: object
    obs_dim: int
    reward_nodes: int
    notes: list = field(default_factory=list)
    # Robot mode: get_observation is ``reads(sense(state))``. The checks sense the sampled
    # states once per task (:func:`sensed_states`) and compile ``reads`` alone: the sensor
    # model's noise costs more to compile than most φs (1.3 s of a 1.4 s go1 check, CPU).
    sense: object = None
    reads: object = None
    privileged: object = None  # robot mode, traced: (the critic's φ, its size)


class _SimOnlyAccess(Exception):
    pass


class _SimOnly:
    """Stands in for ``state.sim`` while tracing: robot-side states and bag replays have
    only ``data`` and ``info``, so a program that reads the simulator's internals would
    train here and break on deployment."""

    def __getitem__(self, key):
        raise _SimOnlyAccess(f"[{key!r}]")

    def __getattr__(self, name):
        raise _SimOnlyAccess(f".{name}")


def _explain_trace_error(e: Exception, what: str) -> Rejected:
    import jax

    if isinstance(e, _SimOnlyAccess):
        return Rejected("shape", f"{what} reads state.sim{e}, which exists only inside the "
                                 "simulator; read state.data and state.info, the fields a "
                                 "robot and a recorded bag also have")
    name = type(e).__name__
    text = str(e).strip().splitlines()[0] if str(e).strip() else ""
    tracer_errors = (jax.errors.TracerBoolConversionError, jax.errors.ConcretizationTypeError,
                     jax.errors.TracerIntegerConversionError, jax.errors.TracerArrayConversionError)
    if isinstance(e, tracer_errors):
        return Rejected("jit", f"{what} cannot be compiled with jax.jit: it turns a traced array "
                               f"into a Python value ({name}). Replace Python `if`/`while`/`int()`"
                               f"/`float()` on arrays with jnp.where, jnp.clip or lax.select. "
                               f"Detail: {text}")
    return Rejected("shape", f"calling {what} on a real state raised {name}: {text}")


def _robot_side(fn):
    def call(*args):
        args = [a._replace(sim=_SimOnly()) if "sim" in getattr(a, "_fields", ()) else a
                for a in args]
        return fn(*args)
    return call


def trace_interface(interface: Interface, constants: dict, transitions, sense=None,
                    sensors: dict | None = None) -> Checked:
    """Stages syntax to shape: load both programs and trace them on one real transition.

    ``transitions()`` returns ``(states, actions, next_states)`` batched along axis 0,
    consecutive steps of real rollouts, so φ and R are checked on what training feeds
    them. It is called after the programs have loaded. ``sense`` (robot mode,
    limen/core/mode.py): φ reads ``sense(state)``, the robot's ``sensors`` only; a φ
    that reads anything else is rejected at stage ``sensors``, naming the field.
    """
    import jax
    import jax.numpy as jnp

    check_static(interface)
    obs_fn = load_function(interface.observation, "observation", OBS_FN, constants)
    rew_fn = load_function(interface.reward, "reward", REWARD_FN, constants)
    states, actions, next_states = transitions()
    notes = []
    one = jax.tree.map(lambda x: x[0], states)
    one_next = jax.tree.map(lambda x: x[0], next_states)

    view = sense or (lambda state: state)
    try:
        obs = jax.eval_shape((lambda s: obs_fn(sense(s))) if sense else _robot_side(obs_fn), one)
    except Exception as e:
        from limen.core.mode import NotSensed, not_sensed_message, simulator_reads
        if sense is not None and isinstance(e, (KeyError, NotSensed)):
            reads = simulator_reads(obs_fn, one) if isinstance(e, NotSensed) else ()
            raise Rejected("sensors", not_sensed_message(
                "get_observation(state)", sensors or {}, e, reads)) from None
        raise _explain_trace_error(e, "get_observation(state)") from None
    notes += observation_shape_notes(obs)

    try:
        rew = jax.eval_shape(_robot_side(rew_fn), one, actions[0], one_next)
    except Exception as e:
        raise _explain_trace_error(e, "compute_reward(state, action, next_state)") from None
    check_reward_shape(rew)

    def reads(seen):
        return obs_fn(seen).astype(jnp.float32)

    def get_observation(state):
        return reads(view(state))

    def reward(state, action, next_state):
        return jnp.reshape(rew_fn(state, action, next_state), ()).astype(jnp.float32)

    return Checked(get_observation, reward, int(obs.shape[0]), reward_node_count(interface.reward), notes,
                   sense, reads if sense else None)


def observation_shape_notes(obs) -> list[str]:
    """Stage shape on what φ returns for one state (a ShapeDtypeStruct): Rejected, or
    notes that do not reject."""
    import jax.numpy as jnp

    if not hasattr(obs, "shape"):
        raise Rejected("shape", f"get_observation returned {type(obs).__name__}; return one "
                                "1-D jnp array (use jnp.concatenate on the features)")
    if len(obs.shape) != 1:
        raise Rejected("shape", f"get_observation returned shape {tuple(obs.shape)}; it must be "
                                "1-D: flatten with .reshape(-1) and jnp.concatenate")
    if not 1 <= obs.shape[0] <= MAX_OBS_DIM:
        raise Rejected("shape", f"get_observation returned {obs.shape[0]} values; the limit is "
                                f"1..{MAX_OBS_DIM}: drop or pool features")
    if not (jnp.issubdtype(obs.dtype, jnp.floating) or jnp.issubdtype(obs.dtype, jnp.integer)
            or obs.dtype == jnp.bool_):
        raise Rejected("shape", f"get_observation returned dtype {obs.dtype}; return float32")
    if obs.dtype != jnp.float32:
        return [f"observation dtype {obs.dtype} is cast to float32"]
    return []


def check_reward_shape(rew) -> None:
    """Stage shape on what R returns for one transition."""
    import jax.numpy as jnp

    if not hasattr(rew, "shape") or rew.shape not in ((), (1,)):
        shape = getattr(rew, "shape", type(rew).__name__)
        raise Rejected("shape", f"compute_reward returned {shape}; it must return one scalar")
    if not (jnp.issubdtype(rew.dtype, jnp.floating) or jnp.issubdtype(rew.dtype, jnp.integer)
            or rew.dtype == jnp.bool_):
        raise Rejected("shape", f"compute_reward returned dtype {rew.dtype}; return float32")


_SENSED: dict = {}  # (id(sense), id(states)) -> (sense, states, what sense reads in them)


def observed_on(checked: Checked, states):
    """(f, inputs) with ``vmap(f)(inputs)`` the values of ``vmap(checked.get_observation)``
    on ``states``: in robot mode the φ alone on the states sensed once."""
    if checked.sense is None:
        return checked.get_observation, states
    return checked.reads, sensed_states(checked.sense, states)


def sensed_states(sense, states):
    """``jax.vmap(sense)(states)``, computed once per sense function and batch of states
    (both kept alive beside the result, so their ids stay theirs)."""
    import jax

    key = (id(sense), id(states))
    if key not in _SENSED:
        if len(_SENSED) >= 8:  # a worker checks one task; a test process, a few
            _SENSED.pop(next(iter(_SENSED)))
        _SENSED[key] = (sense, states, jax.jit(jax.vmap(sense))(states))
    return _SENSED[key][2]


def run_checks(checked: Checked, states, actions, next_states) -> list[str]:
    """Stages jit and finite: compile φ and R together and run them on real transitions.

    Returns notes (warnings that do not reject). Safe to run beside the trainer's compile.
    """
    import jax

    get_observation, seen = observed_on(checked, states)
    both = jax.jit(lambda o, s, a, n: (jax.vmap(get_observation)(o),
                                       jax.vmap(checked.compute_reward)(s, a, n)))
    try:
        batch_obs, batch_rew = both(seen, states, actions, next_states)
    except Exception as e:
        raise _explain_trace_error(e, "the interface under jax.jit(jax.vmap(...))") from None
    return _verdict(batch_obs, batch_rew)


def _verdict(batch_obs, batch_rew) -> list[str]:
    """Stage finite on φ's and R's values over the sample: the notes, or Rejected."""
    import numpy as np

    batch_obs, batch_rew = np.asarray(batch_obs, np.float64), np.asarray(batch_rew, np.float64)
    if not np.all(np.isfinite(batch_obs)):
        bad = np.unique(np.nonzero(~np.isfinite(batch_obs))[1])[:8].tolist()
        raise Rejected("finite", f"get_observation produced NaN or inf at indices {bad} on real "
                                 "states; guard divisions (jnp.maximum(den, 1e-6)) and logs")
    if not np.all(np.isfinite(batch_rew)):
        raise Rejected("finite", "compute_reward produced NaN or inf on real transitions; guard "
                                 "divisions and logs")
    if np.max(np.abs(batch_obs)) > 1e4:
        return [f"observation values reach {np.max(np.abs(batch_obs)):.3g}; scale features "
                "to about [-1, 1]"]
    return []


def run_checks_together(checkeds: list, states, actions, next_states) -> list:
    """:func:`run_checks` on many programs of one task in a single compile (check-task
    checks one φ per hint feature: 2.5-4x faster than a compile each on gridworld-hard's
    34). Per program, in order: its notes, or the :class:`Rejected`. Where the joint
    compile fails, each program is compiled alone, so a failure names its own program."""
    import jax

    jobs = [observed_on(c, states) for c in checkeds]
    inputs = list({id(seen): seen for _, seen in jobs}.values())  # states, or sensed once
    where = [next(i for i, x in enumerate(inputs) if x is seen) for _, seen in jobs]

    def every(ins, s, a, n):
        return [(jax.vmap(get_observation)(ins[w]), jax.vmap(c.compute_reward)(s, a, n))
                for (get_observation, _), w, c in zip(jobs, where, checkeds)]
    try:
        values = jax.jit(every)(inputs, states, actions, next_states)
    except Exception:
        values = None
    out = []
    for i, c in enumerate(checkeds):
        try:
            out.append(_verdict(*values[i]) if values is not None
                       else run_checks(c, states, actions, next_states))
        except Rejected as e:
            out.append(e)
    return out


def check_interface(interface: Interface, constants: dict, transitions, sense=None,
                    sensors: dict | None = None) -> Checked:
    """Every stage, in order."""
    checked = trace_interface(interface, constants, transitions, sense, sensors)
    checked.notes += run_checks(checked, *transitions())
    return checked


# ---------------------------------------------------------------- export


def _definitions(tree: ast.Module) -> dict[str, str]:
    """Top-level name -> a dump of the statement that defines it."""
    defs = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            defs[node.name] = ast.dump(node)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        defs[n.id] = ast.dump(node)
    return defs


class _Rename(ast.NodeTransformer):
    def __init__(self, names, suffix):
        self.names, self.suffix = names, suffix

    def visit_Name(self, node):
        if node.id in self.names:
            node.id += self.suffix
        return node

    def visit_FunctionDef(self, node):
        if node.name in self.names:
            node.name += self.suffix
        self.generic_visit(node)
        return node

    def visit_arg(self, node):
        if node.arg in self.names:
            node.arg += self.suffix
        return node


def combine(interface: Interface, header: str = "") -> str:
    """One standalone module defining both functions, loadable by ``Interface.from_text``.

    When the two programs define the same top-level name differently, the reward
    program's copies are renamed so each function keeps the helpers it was written with.
    """
    head = "".join(f"# {line}".rstrip() + "\n" for line in header.strip().splitlines())
    head += "\n" if head else ""
    if interface.observation == interface.reward:
        return head + interface.observation.rstrip() + "\n"
    rew = ast.parse(interface.reward)
    obs_defs, rew_defs = _definitions(ast.parse(interface.observation)), _definitions(rew)
    clash = {n for n in obs_defs.keys() & rew_defs.keys() if obs_defs[n] != rew_defs[n]}
    clash |= {OBS_FN} & rew_defs.keys()  # the reward program's φ must not replace the real one
    clash.discard(REWARD_FN)
    reward_text = ast.unparse(_Rename(clash, "_r").visit(rew)) if clash else interface.reward
    return (head + "# ---- observation program ----\n" + interface.observation.rstrip()
            + "\n\n\n# ---- reward program ----\n" + reward_text.rstrip() + "\n")


def exported(interface: Interface, header: str, constants: dict) -> str:
    """:func:`combine` with the task constants it uses spelled out after the header
    comment, so the file runs outside LIMEN (on a robot, in ``limen eval``)."""
    text = combine(interface, header)
    preamble = constants_preamble(text, constants)
    if not preamble:
        return text
    cut = text.index("\n\n") + 2  # after the header comment, before the programs
    return text[:cut] + preamble + text[cut:]


def constants_preamble(source: str, constants: dict) -> str:
    """Definitions of the task constants ``source`` uses without defining them.

    Programs may lean on names the task provides (``H``, ``FLOOR``, ``DIRECTIONS``...);
    an exported file spells them out so it also runs outside LIMEN, e.g. on a robot.
    """
    import numpy as np

    tree = ast.parse(source)
    defined = set(_definitions(tree))
    used = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
    lines = []
    for name in sorted((used - defined) & constants.keys()):
        value = constants[name]
        if isinstance(value, (bool, int, float)):
            lines.append(f"{name} = {value!r}")
        else:
            lines.append(f"{name} = jnp.array({np.asarray(value).tolist()!r})")
    if not lines:
        return ""
    return ("import jax.numpy as jnp\n\n# Task constants this interface uses (from the task file)\n"
            + "\n".join(lines) + "\n\n")
