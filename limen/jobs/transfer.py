"""Transfer success: a trained policy rolled out in the task's native simulator (plain
``mujoco``, float64, another integrator build than MJX's), N episodes, under the same
sensor model in robot mode. MJX success is what the policy was selected on; transfer
success says whether that survives a different simulator, as a first step to a robot.
"""

from __future__ import annotations

import time

import numpy as np


def transfer(task, interface, policy, episodes: int, first_seed: int = 0) -> dict:
    """Roll ``policy`` out ``episodes`` times (seeds first_seed, first_seed + 1, ...)."""
    from limen.jobs.rollout import interface_functions, rollout

    if task.native is None:
        raise ValueError(f"task {task.name} has no native simulator to transfer to")
    if episodes < 1:
        raise ValueError("--transfer needs at least 1 episode")
    t0 = time.perf_counter()
    wins, steps = [], []
    with _on_the_cpu():
        functions = interface_functions(task, interface)  # compiled once, not per episode
        for seed in range(first_seed, first_seed + episodes):
            traj = rollout(task, interface, policy, seed=seed, functions=functions)
            wins.append(bool(traj.success))
            steps.append(traj.steps)
    return {"episodes": episodes, "success": float(np.mean(wins)),
            "mean_steps": float(np.mean(steps)), "observe": task.observe,
            "first_seed": first_seed, "seconds": time.perf_counter() - t0}


def _on_the_cpu():
    """JAX on the CPU for the rollouts: a step's φ, R and sensor errors are tiny calls, and
    on a GPU each is a launch (on an H200, 100 Go1 episodes did not finish in 5 minutes on
    the GPU and took 45-148 s on the CPU)."""
    import contextlib

    import jax

    try:
        return jax.default_device(jax.devices("cpu")[0])
    except RuntimeError:  # no CPU backend in this process (JAX_PLATFORMS names none)
        return contextlib.nullcontext()


def transfer_job(task: str, observation: str, reward: str, policy_dir: str, episodes: int,
                 observe: str = "sim", first_seed: int = 0, progress=None) -> dict:
    """:func:`transfer` in a sandboxed worker (the interface is untrusted code)."""
    from limen.training.policy import load_policy
    from limen.core.interface import Interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()
    t = load_task(task, observe)
    return transfer(t, Interface(observation, reward), load_policy(policy_dir), episodes,
                    first_seed)


def keep(policy_dir, result: dict, task: str, mjx_success: float | None) -> dict:
    """``result`` with what it was rolled from, written to ``policy_dir/transfer.json``:
    the bundle keeps its transfer, and a run's ``limen show``/``report`` read it there."""
    import json
    from pathlib import Path

    from limen.core.store import atomic_write

    record = {**result, "task": task, "policy": str(policy_dir), "mjx_success": mjx_success}
    atomic_write(Path(policy_dir) / "transfer.json", json.dumps(record, indent=1))
    return record


def describe(result: dict, mjx_success: float | None) -> str:
    """One line: transfer success beside the MJX success it came from."""
    mjx = f"MJX {mjx_success:.3f}, " if mjx_success is not None else ""
    ratio = (f" ({result['success'] / mjx_success:.2f} x MJX)"
             if mjx_success else "")
    return (f"transfer to native MuJoCo ({result['observe']} mode): {mjx}native "
            f"{result['success']:.3f}{ratio} over {result['episodes']} episodes "
            f"({result['seconds']:.0f} s)")
