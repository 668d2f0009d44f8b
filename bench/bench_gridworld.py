"""Throughput and per-candidate cost on a gridworld task, measured in one run.

1. Raw xminigrid: ``env.step`` under ``jax.vmap`` with random actions and
   xminigrid's own auto-reset wrapper, the same batch of environments.
2. LIMEN's train function: env step + φ + R + PPO update (one ``advance`` chunk),
   with the default interface and with a larger offline-evolved one.
   The ratio of 2 to 1 is printed: how much of the raw simulator speed training keeps.
3. Seconds per candidate as the evolution loop pays them (check, compile, run): in one
   sandboxed worker with the task's XLA flags, as ``limen evolve`` runs it, the first
   candidate (worker start included), then a candidate stopped by the cascade and another
   that trains the full 3-seed budget.

    python bench/bench_gridworld.py --task gridworld-easy [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# This process and the sandboxed worker both use the accelerator: no preallocation.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '?')}"


def raw_env_steps_per_s(task, num_envs: int, steps: int) -> float:
    from xminigrid.wrappers import GymAutoResetWrapper

    env, params = task.simulator  # the task's own xminigrid env and ruleset
    env = GymAutoResetWrapper(env)

    @jax.jit
    def run(key):
        ts = jax.vmap(env.reset, (None, 0))(params, jax.random.split(key, num_envs))

        def body(ts, k):
            a = jax.random.randint(k, (num_envs,), 0, 6)
            ts = jax.vmap(env.step, (None, 0, 0))(params, ts, a)
            return ts, ts.reward.sum()
        _, r = jax.lax.scan(body, ts, jax.random.split(key, steps))
        return r.sum()

    run(jax.random.key(0)).block_until_ready()
    t0 = time.perf_counter()
    run(jax.random.key(1)).block_until_ready()
    return num_envs * steps / (time.perf_counter() - t0)


def train_steps_per_s(task, interface, budget, chunks_to_time=2):
    from limen.training.evaluate import check
    from limen.training.config import PPOConfig
    from limen.training.trainer import compile_trainer, make_trainer

    c = check(task, interface)
    trainer = make_trainer(task, c.get_observation, c.compute_reward, c.obs_dim, budget,
                           PPOConfig())
    keys = jax.random.split(jax.random.key(0), budget.seeds)
    _, advance, runner, compile_s = compile_trainer(trainer, keys)
    runner, m = advance(runner)  # first call: warm-up
    jax.block_until_ready(m)
    t0 = time.perf_counter()
    for _ in range(chunks_to_time):
        runner, m = advance(runner)
    jax.block_until_ready(m)
    dt = time.perf_counter() - t0
    return trainer.steps_per_chunk * budget.seeds * chunks_to_time / dt, compile_s, c.obs_dim


def candidate_seconds(worker, task_name: str, interface, budget: dict) -> dict:
    """One candidate through the sandboxed worker, exactly as ``limen evolve`` runs it."""
    t0 = time.perf_counter()
    out = worker.run("limen.jobs.evaluate:evaluate_job",
                     {"task": task_name, "observation": interface.observation,
                      "reward": interface.reward, "budget": budget, "ppo": {}, "seed": 0})
    wall = time.perf_counter() - t0
    if not out.ok:
        raise RuntimeError(out.error)
    r = out.value
    t = r["timings"]
    return {"wall_s": wall, "check_s": t["check_s"], "compile_s": t.get("compile_s", 0),
            "run_s": t.get("run_s", 0), "stage": r["stage"], "fitness": r["fitness"],
            "steps_per_seed": r.get("steps_per_seed")}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="gridworld-easy")
    ap.add_argument("--num-envs", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-candidates", action="store_true")
    args = ap.parse_args()

    from limen.safety.program import Interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg
    from offline_chain import offline_chain

    cpu_linalg.install()  # before this process's JAX work (limen/training/cpu_linalg.py)
    task = load_task(args.task)
    budget = task.budget if args.num_envs is None else task.budget._replace(num_envs=args.num_envs)
    default = Interface(task.default_observation, task.default_reward)
    # A larger interface for the train-function rows and the cascade candidate, and another
    # for the full-budget one: a warm worker compiling the same program twice would reuse
    # XLA's autotuning results and flatter the second compile.
    chain = offline_chain(task, 8)
    evolved, evolved_b = chain[5], chain[7]
    if evolved_b == evolved:
        raise SystemExit("the offline mutator repeated itself: pick other seeds")

    rows = {"device": device_name(), "host": platform.node(), "task": task.name,
            "num_envs": budget.num_envs, "seeds": budget.seeds}
    steps_raw = budget.num_steps * 8
    rows["raw_env_steps_per_s"] = raw_env_steps_per_s(task, budget.num_envs, steps_raw)
    for label, iface in (("default", default), ("evolved", evolved)):
        sps, compile_s, dim = train_steps_per_s(task, iface, budget)
        rows[f"train_steps_per_s_{label}"] = sps
        rows[f"train_compile_s_{label}"] = compile_s
        rows[f"obs_dim_{label}"] = dim
        rows[f"ratio_{label}"] = sps / rows["raw_env_steps_per_s"]

    if not args.skip_candidates:
        from limen.safety.sandbox import Limits, Worker
        from limen.core.task import worker_env

        # As in a run: one worker serves every candidate. The first job pays the worker's
        # start (imports, sampling states); then a candidate the cascade stops (threshold
        # above any success) and one that trains the full budget.
        with Worker(Limits(1800, 60_000), env=worker_env(task)) as w:
            rows["candidate_first"] = candidate_seconds(w, task.name, default,
                                                        {"cascade_threshold": 1.01})
            rows["candidate_cascade"] = candidate_seconds(w, task.name, evolved,
                                                          {"cascade_threshold": 1.01})
            rows["candidate_full"] = candidate_seconds(w, task.name, evolved_b, {})

    print(f"\n== {task.name} on {rows['device']} ({budget.num_envs} envs x {budget.seeds} seeds)")
    print(f"raw xminigrid env.step (random actions)  {rows['raw_env_steps_per_s']:>12,.0f} steps/s")
    for label in ("default", "evolved"):
        print(f"train, {label:8s} interface (obs {rows[f'obs_dim_{label}']:3d})   "
              f"{rows[f'train_steps_per_s_{label}']:>12,.0f} steps/s   ratio to raw "
              f"{rows[f'ratio_{label}']:.2f}   compile {rows[f'train_compile_s_{label}']:.1f}s")
    for key in ("candidate_first", "candidate_cascade", "candidate_full"):
        if key in rows:
            c = rows[key]
            print(f"{key:18s} wall {c['wall_s']:6.1f}s = check {c['check_s']:.1f} + compile "
                  f"{c['compile_s']:.1f} + run {c['run_s']:.1f} (+ rest); "
                  f"stage {c['stage']}, {c['steps_per_seed']:,} steps/seed, "
                  f"success {c['fitness']:.2f}")
    if "candidate_full" in rows:
        ref = (122.0, 155.0)  # the reference implementation on one H100 (project brief)
        w = rows["candidate_full"]["wall_s"]
        print(f"full candidate vs reference 122-155 s on H100: {w / ref[1]:.3f}-{w / ref[0]:.3f} "
              f"of its time (target <= 0.1)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
