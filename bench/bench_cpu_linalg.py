"""LIMEN's CPU Cholesky and triangular solves (limen/training/cpu_linalg.py) against jaxlib's LAPACK
lowering, at MJX's sizes (Panda nv = 9, Go1 nv = 18), then one batched MJX Go1 step.
Each side runs in its own process (the lowering is chosen per process); ratios are ours
over LAPACK's, measured in this one run.

    python bench/bench_cpu_linalg.py [--envs 1024] [--steps 20]
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ros import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _timed(f, *args, reps=5):
    import jax

    jax.block_until_ready(f(*args))  # compile
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t)
    return best


def measure(ours: bool, envs: int, steps: int) -> dict:
    import numpy as np
    import jax
    import jax.numpy as jnp
    import jax.scipy.linalg as jsl

    from limen.core.task import load_task

    if ours:  # LAPACK's side installs nothing: loading the task below leaves JAX as it is
        from limen.training import cpu_linalg
        cpu_linalg.install()
    out = {}
    for n in (9, 18):
        m = np.random.default_rng(0).normal(size=(envs, n, n)).astype(np.float32)
        a = jnp.asarray(m @ m.transpose(0, 2, 1) + n * np.eye(n, dtype=np.float32))
        b = jnp.ones((envs, n), jnp.float32)
        reps = 50
        chol = jax.jit(lambda a: jax.lax.fori_loop(
            0, reps, lambda i, c: c + 1e-3 * jnp.linalg.cholesky(a), jnp.zeros_like(a)))
        solve = jax.vmap(lambda c, b: jsl.cho_solve((c, False), b))
        c = jnp.swapaxes(jnp.linalg.cholesky(a), -1, -2)  # upper, as MJX's cho_factor
        sol = jax.jit(lambda c, b: jax.lax.fori_loop(
            0, reps, lambda i, x: x + 1e-3 * solve(c, b + x), jnp.zeros_like(b)))
        out[f"cholesky_n{n}_ms"] = 1e3 * _timed(chol, a) / reps
        out[f"cho_solve_n{n}_ms"] = 1e3 * _timed(sol, c, b) / reps
    task = load_task("go1-push")
    keys = jax.random.split(jax.random.key(0), envs)
    states = jax.jit(jax.vmap(task.reset))(keys)
    step = jax.vmap(task.step)
    roll = jax.jit(lambda s: jax.lax.fori_loop(
        0, steps, lambda i, s: step(keys, s, jnp.zeros((envs, 12))).state, s))
    t = time.perf_counter()
    jax.block_until_ready(roll(states))
    out["go1_compile_and_first_s"] = time.perf_counter() - t
    out["go1_env_steps_per_s"] = envs * steps / _timed(roll, states, reps=3)
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--timeout", type=int, default=1200, help="seconds per side")
    p.add_argument("--side", choices=["lapack", "limen"], help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.side:
        print(json.dumps(measure(args.side == "limen", args.envs, args.steps)))
        return
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT))
    sides = {}
    for side in ("lapack", "limen"):
        try:  # LAPACK's side can hang for good (the reason for limen/training/cpu_linalg.py)
            run = subprocess.run([sys.executable, __file__, "--side", side, "--envs",
                                  str(args.envs), "--steps", str(args.steps)], env=env,
                                 capture_output=True, text=True, check=True,
                                 timeout=args.timeout)
            sides[side] = json.loads(run.stdout.strip().splitlines()[-1])
        except subprocess.TimeoutExpired:
            print(f"{side}: no result in {args.timeout} s (hung?)")
            sides[side] = {}
    print(f"machine: {machine()}; {args.envs} envs")
    print(f"{'':28} {'LAPACK':>10} {'LIMEN':>10} {'ratio':>7}")
    for key in sides["limen"] or sides["lapack"]:
        a, b = sides["lapack"].get(key, float("nan")), sides["limen"].get(key, float("nan"))
        print(f"{key:28} {a:10.3f} {b:10.3f} {b / a:7.2f}")


if __name__ == "__main__":
    main()
