"""A task's behaviour as numbers, to compare one implementation of a task with another.

`trace(task, step)` resets from fixed keys and steps fixed actions, and keeps every leaf
of the state (MuJoCo tasks: the physics state and every `info` entry), the done flags
and the metric vector. tests/fixtures/tasks_before_builder.npz holds these traces made
by the tasks as they were before limen.authoring (commit 5b9c805), by running this file
there: `python tests/task_trace.py OUT.npz` with that checkout first on the path.
It uses only the Task API both versions share."""

from __future__ import annotations

import sys

import numpy as np

STEPS = 20
RESET_KEYS = (0, 1, 7)
MUJOCO_DATA = ("qpos", "qvel", "ctrl", "act", "time", "qacc", "actuator_force")


def make_task(name: str):
    """The task as tests/test_mujoco.py builds it (Go1 with 40-step episodes), else by name."""
    if name == "go1-push":
        from limen_tasks import go1_push
        return go1_push.make(max_steps=40)
    if name == "panda-track":
        from limen_tasks import panda_track
        return panda_track.make(max_steps=500)
    from limen.core.task import load_task
    return load_task(name)


def _leaves(prefix: str, state, mujoco: bool) -> dict:
    import jax

    out, tree = {}, state
    if mujoco:  # the physics state that moves, and every reading
        d = state.sim["data"]
        out = {f"{prefix}data.{k}": np.asarray(getattr(d, k)) for k in MUJOCO_DATA}
        tree, prefix = state.info, f"{prefix}info"
    for path, v in jax.tree_util.tree_flatten_with_path(tree)[0]:
        if jax.dtypes.issubdtype(v.dtype, jax.dtypes.prng_key):
            v = jax.random.key_data(v)
        out[prefix + jax.tree_util.keystr(path)] = np.asarray(v)
    return out


def trace(task, step=None) -> dict:
    """leaf name -> array: ``reset/<leaf>`` stacks the resets from RESET_KEYS, ``step/<leaf>``
    the STEPS states after seeded random actions from the reset of key 5."""
    import jax
    import jax.numpy as jnp

    step = step or jax.jit(task.step)
    mujoco = not task.discrete
    reset = jax.jit(task.reset)
    rows = {"reset": [_leaves("", reset(jax.random.key(k)), mujoco) for k in RESET_KEYS],
            "step": []}
    rng = np.random.default_rng(0)
    if task.discrete:
        actions = rng.integers(0, task.num_actions, STEPS).astype(np.int32)
    else:
        actions = rng.uniform(-1.2, 1.2, (STEPS, task.action_dim)).astype(np.float32)
    state = reset(jax.random.key(5))
    for i, a in enumerate(actions):
        o = step(jax.random.key(100 + i), state, jnp.asarray(a))
        state = o.state
        rows["step"].append({**_leaves("", state, mujoco), "done": np.asarray(o.done),
                             "metric": np.asarray(o.metric)})
    return {f"{kind}/{leaf}": np.stack([r[leaf] for r in got])
            for kind, got in rows.items() for leaf in got[0]}


TASKS = ("gridworld-easy", "gridworld-medium", "gridworld-hard", "go1-push", "panda-track")

if __name__ == "__main__":
    import os

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from limen.training import cpu_linalg
    cpu_linalg.install()
    traces = {}
    for name in TASKS:
        for key, value in trace(make_task(name)).items():
            traces[f"{name}:{key}"] = value
        print(name, flush=True)
    np.savez_compressed(sys.argv[1], **traces)


GOLDEN = __import__("pathlib").Path(__file__).parent / "fixtures" / "tasks_before_builder.npz"


def differences(name: str, got: dict, rtol: float = 1e-5, scale: float = 1e-4) -> list[str]:
    """Where ``got`` (a trace of task ``name``) leaves the fixture's: integers and flags
    exactly, floats within ``rtol`` plus ``scale`` times the leaf's largest value. Another
    CPU rounds the last bits apart and 20 float32 physics steps grow that: on an AMD EPYC
    (no AVX-512) go1-push's qacc, qvel and gyro differed by up to 2.4e-5 of their largest
    value; a changed formula moves a leaf by far more."""
    golden = np.load(GOLDEN)
    want = {k.split(":", 1)[1]: golden[k] for k in golden.files if k.startswith(name + ":")}
    assert want, f"no trace of {name} in {GOLDEN.name}"
    out = [f"{k}: missing" for k in sorted(set(want) - set(got))]
    out += [f"{k}: not in the fixture" for k in sorted(set(got) - set(want))]
    for k in sorted(set(want) & set(got)):
        a, b = want[k], np.asarray(got[k])
        if a.shape != b.shape or a.dtype != b.dtype:
            out.append(f"{k}: {b.dtype}{b.shape}, was {a.dtype}{a.shape}")
        elif a.dtype.kind == "f":
            atol = max(1e-6, scale * float(np.nanmax(np.abs(a), initial=0.0)))
            if not np.allclose(b, a, rtol=rtol, atol=atol, equal_nan=True):
                out.append(f"{k}: max abs difference {np.nanmax(np.abs(b - a)):.3g}")
        elif not np.array_equal(a, b):
            out.append(f"{k}: {int(np.sum(a != b))} values differ")
    return out
