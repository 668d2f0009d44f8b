"""The gate's allowlist: the API surfaces a program may reach, decided by what its names
refer to. Programs may use ``jax.numpy``, ``jax.lax``, ``jax.nn``, ``jax.random``,
``jax.scipy.special``/``stats``, ``jax.tree``, ``math``, ``functools.partial``/``reduce``
and a few of ``jax``'s own names (``jax.vmap``, ``jax.jit``); any chain from a module
that leaves them (``jax.version.subprocess``) is rejected, naming the line and the
chain. This is for early, clear rejections; the wall is the tracing process's
(limen/safety/wall.py), which holds whatever the gate misses.

Inside the surfaces, denied APIs stay denied:
``jnp.save``, ``jax.debug.callback`` or ``jax.extend`` are denied when reached from
a module: directly, through ``import ... as`` / ``from ... import``, or through a
name assigned a module (``m = jnp; m.save``). The same names on other values are
fine, so a paper-style ``features.extend([...])`` on a list passes.

To stay sound without running anything, a module object may only be used by
taking an attribute of it (``jnp.zeros``), by calling it, or by binding it to a
plain name (followed through any chain of such names). A module passed to a
function, held in a container, returned, used as a default, unpacked with ``*``
or in any other expression is rejected: past that point the check could not tell
where it went.
"""

from __future__ import annotations

import ast
import importlib
import types
import warnings

# Reach files, host callbacks, devices or JAX's global state: denied on the modules
# and on everything reached from them by attribute.
DENIED_MODULE_ATTRS = {
    "load", "save", "savez", "savez_compressed", "fromfile", "tofile", "loadtxt", "savetxt",
    "genfromtxt", "memmap", "debug", "callback", "pure_callback", "io_callback",
    "host_callback", "experimental", "profiler", "config", "distributed", "extend", "ffi",
    "dlpack", "from_dlpack", "device_put", "device_get", "devices", "local_devices",
    "clear_caches", "monitoring", "export", "stages", "sharding",
}
# Denied on every value, whatever it is: strings format themselves by reading
# attributes ("{0.__class__}".format(x)), and arrays carry their device buffers.
DENIED_ANY_ATTRS = {
    "format", "format_map", "devices", "device", "to_device", "sharding",
    "addressable_data", "addressable_shards", "global_shards", "unsafe_buffer_pointer",
    "copy_to_host_async", "device_buffer", "device_buffers",
}
WHY = "it reaches files, callbacks, devices or JAX's global settings"
SURFACES = ("jax.numpy", "jax.lax", "jax.nn", "jax.random", "jax.scipy.special",
            "jax.scipy.stats", "jax.tree", "jax.tree_util", "math")
# Modules that are only a way into the surfaces: these names of theirs, no others.
STEPS = {"jax": {"numpy", "lax", "nn", "random", "scipy", "tree", "tree_util", "vmap", "jit",
                 "Array", "grad", "value_and_grad", "checkpoint", "remat"},
         "jax.scipy": {"special", "stats"}, "functools": {"partial", "reduce"}}
SURFACE_NAMES = ", ".join(SURFACES[:5]) + ", math, functools.partial, jax.vmap and jax.jit"
WHY_ANY = "string formatting reads attributes; arrays hand out their device buffers"
DATA = (int, float, complex, bool, str, bytes, type(None))  # constants carry no APIs


class _Unknown:
    """An attribute of a module that could not be looked up here: maybe a module."""

    __name__ = "an unresolved module attribute"


UNKNOWN = _Unknown()


def _preset() -> dict[str, set]:
    """What ``load_function`` puts in every program's namespace."""
    import math

    import jax
    import jax.numpy as jnp
    return {"jax": [jax], "jnp": [jnp], "math": [math]}


def _moduleish(obj) -> bool:
    return isinstance(obj, types.ModuleType) or obj is UNKNOWN


def _in_surface(name: str) -> bool:
    return any(name == s or name.startswith(s + ".") for s in SURFACES)


def leaves_surfaces(obj, attr: str) -> bool:
    """Whether ``obj.attr`` (``obj`` a library object) steps outside the allowed surfaces."""
    if not isinstance(obj, types.ModuleType):
        return obj is not UNKNOWN  # attributes of library functions and classes
    name = getattr(obj, "__name__", "")
    if name in STEPS:
        return attr not in STEPS[name]
    if not _in_surface(name):
        return True
    child = _child(obj, attr)
    return isinstance(child, types.ModuleType) and not (
        _in_surface(child.__name__) or child.__name__ in STEPS)


def _child(obj, attr: str):
    """``obj.attr`` for a trusted object, looked up without running the program."""
    if obj is UNKNOWN or attr.startswith("_") or attr in DENIED_MODULE_ATTRS:
        return UNKNOWN if _moduleish(obj) else None  # the attribute itself is rejected
    with warnings.catch_warnings():  # deprecated names warn on lookup
        warnings.simplefilter("ignore")
        try:
            return getattr(obj, attr)
        except Exception:  # a module: maybe a submodule not imported here yet
            if isinstance(obj, types.ModuleType) and _in_surface(f"{obj.__name__}.{attr}"):
                try:
                    return importlib.import_module(f"{obj.__name__}.{attr}")
                except Exception:
                    return UNKNOWN
            return UNKNOWN if isinstance(obj, types.ModuleType) else None


def _unique(objs) -> list:
    """``objs`` without repeats, by identity: library objects need not be hashable."""
    return list({id(o): o for o in objs}.values())


def resolve(node: ast.AST, env: dict[str, list]) -> list | None:
    """The trusted objects an expression may be, or None for a value of the program's own
    (a call's result, a literal, a parameter): those cannot be modules, because a module
    never reaches them (see the module docstring)."""
    if isinstance(node, ast.Name):
        return list(env[node.id]) if node.id in env else None
    if isinstance(node, ast.Attribute):
        base = resolve(node.value, env)
        if base is None:
            return None
        return _unique(o for o in (_child(obj, node.attr) for obj in base) if o is not None)
    return None


def _owner(objs: list, node: ast.AST) -> str:
    """How to name what ``node`` refers to in a message: its module, else its source."""
    names = {o.__name__ if isinstance(o, types.ModuleType) else ast.unparse(node) for o in objs}
    return " or ".join(sorted(names))


def _import_bindings(node, allowed: set[str]):
    """Names an import binds; only ``allowed`` modules are imported (here, to look them up)."""
    if isinstance(node, ast.Import):
        for a in node.names:
            if a.name in allowed:
                if a.asname:
                    yield a.asname, [importlib.import_module(a.name)]
                else:
                    yield a.name.split(".")[0], [importlib.import_module(a.name.split(".")[0])]
    elif isinstance(node, ast.ImportFrom) and node.module in allowed and not node.level:
        module = importlib.import_module(node.module)
        for a in node.names:
            child = _child(module, a.name)
            if child is not None:
                yield a.asname or a.name, [child]


def _assign_pairs(node):
    """(target Name, value expression) pairs of a plain assignment, element by element."""
    if isinstance(node, ast.Assign):
        targets, value = node.targets, node.value
    elif isinstance(node, ast.AnnAssign) and node.value is not None:
        targets, value = [node.target], node.value
    else:
        return
    for t in targets:
        if isinstance(t, ast.Name):
            yield t, value
        elif _unpacks(t, value):
            yield from zip(t.elts, value.elts)


def _unpacks(target, value) -> bool:
    """``a, b = x, y``: names on the left, as many plain expressions on the right."""
    return (isinstance(target, (ast.Tuple, ast.List)) and isinstance(value, (ast.Tuple, ast.List))
            and len(target.elts) == len(value.elts)
            and all(isinstance(e, ast.Name) for e in target.elts)
            and not any(isinstance(e, ast.Starred) for e in value.elts))


def bindings(tree: ast.Module, allowed: set[str]) -> dict[str, list]:
    """Every name that may hold a trusted object, with the objects it may hold. One
    program-wide table (not per scope): a name bound to a module anywhere is taken
    to be that module everywhere, which can only reject more."""
    env = _preset()
    nodes = list(ast.walk(tree))
    changed = True
    while changed:  # to a fixed point, so `n = m` after `m = jnp` in any order is followed
        changed = False
        found = [b for node in nodes for b in _import_bindings(node, allowed)]
        for node in nodes:
            for target, value in _assign_pairs(node):
                objs = resolve(value, env)
                if objs:
                    found.append((target.id, objs))
        for name, objs in found:
            have = {id(o) for o in env.get(name, [])}
            new = [o for o in objs if id(o) not in have]
            if new:
                env.setdefault(name, []).extend(new)
                changed = True
    return env


def _allowed_place(node, parent, grandparent) -> bool:
    """Where a module may appear: ``m.attr``, ``m(...)``, ``name = m``, ``a, b = m, x``."""
    if isinstance(parent, ast.Attribute) and parent.value is node:
        return True
    if isinstance(parent, ast.Call) and parent.func is node:
        return True
    if isinstance(parent, (ast.Assign, ast.AnnAssign)) and parent.value is node:
        targets = parent.targets if isinstance(parent, ast.Assign) else [parent.target]
        return all(isinstance(t, ast.Name) for t in targets)
    if isinstance(parent, (ast.Tuple, ast.List)) and isinstance(grandparent, ast.Assign) \
            and grandparent.value is parent:
        return all(_unpacks(t, parent) for t in grandparent.targets)
    return False


def first_violation(tree: ast.Module, allowed: set[str]) -> tuple[int, str] | None:
    """(line, what to change) of the first chain that leaves the surfaces, denied API or
    untracked module, or None. ``allowed``: the importable modules (others are the import
    policy's to reject). Never raises: what it cannot read it rejects."""
    try:
        return _first_violation(tree, allowed)
    except Exception as e:  # noqa: BLE001  (the gate must not fail on what it inspects)
        return 0, f"the gate could not read this program ({type(e).__name__}); simplify it"


def _first_violation(tree: ast.Module, allowed: set[str]) -> tuple[int, str] | None:
    env = bindings(tree, allowed)
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    # In source order, inner chains first: `jax.version` is named before `jax.version.os`.
    order = sorted(ast.walk(tree), key=lambda n: (getattr(n, "lineno", 0),
                                                  getattr(n, "col_offset", 0),
                                                  getattr(n, "end_col_offset", 0)))
    for node in order:
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                if a.name not in STEPS.get(node.module, {a.name}):
                    return line, (f"`from {node.module} import {a.name}` leaves the API "
                                  f"surfaces programs may use ({SURFACE_NAMES})")
                if a.name in DENIED_MODULE_ATTRS | DENIED_ANY_ATTRS:
                    return line, (f"`from {node.module} import {a.name}` is not allowed ({WHY})")
        if isinstance(node, ast.Attribute):
            if node.attr in DENIED_ANY_ATTRS:
                return line, f"`.{node.attr}` is not allowed on any value ({WHY_ANY})"
            base = [o for o in resolve(node.value, env) or () if not isinstance(o, DATA)]
            if any(leaves_surfaces(o, node.attr) for o in base):
                return line, (f"`{ast.unparse(node)}` leaves the API surfaces programs may use "
                              f"({SURFACE_NAMES})")
            if base and not isinstance(node.ctx, ast.Load):
                return line, (f"`{ast.unparse(node)}` changes a module or a library object; "
                              f"programs may only read them")
            if node.attr in DENIED_MODULE_ATTRS and base:
                full, src = f"{_owner(base, node.value)}.{node.attr}", ast.unparse(node)
                alias = "" if full == src else f" (that is `{full}`)"
                return line, f"`{src}`{alias} is not allowed ({WHY})"
        if isinstance(node, (ast.Name, ast.Attribute)) and isinstance(node.ctx, ast.Load):
            modules = [o for o in resolve(node, env) or () if _moduleish(o)]
            parent = parents.get(node)
            if modules and not _allowed_place(node, parent, parents.get(parent)):
                src, full = ast.unparse(node), _owner(modules, node)
                alias = "" if full == src else f" ({full})"
                return line, (f"the module `{src}`{alias} is used as a value: passed, returned, "
                              f"put in a container or an expression; use its functions "
                              f"directly (`jnp.zeros(3)`) or give it a plain name (`np = jnp`)")
    return None
