"""Throughput and default-interface training on a MuJoCo task, measured in one run.

1. Raw MJX: the task's ``step`` under ``jax.vmap`` with random actions and auto-reset,
   ``--num-envs`` environments (compile timed apart).
2. Training: ``evaluate_interface`` with the default interface (φ raw state, sparse
   success R) at the given budget; env steps/s counts every seed's steps.
3. Native MuJoCo: ``mj_step``-based control steps/s of one environment (the rollout's
   simulator), and the trained policy's native rollout success (``--rollout``).

    python bench/bench_mujoco.py --task go1-push --full-steps 30000000 --seeds 1 --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402


def raw_mjx(task, num_envs: int, steps: int) -> tuple[float, float]:
    v_reset, v_step = jax.vmap(task.reset), jax.vmap(task.step)

    def run(key):
        state = v_reset(jax.random.split(key, num_envs))

        def body(state, k):
            ka, ks, kr = jax.random.split(k, 3)
            a = jax.random.uniform(ka, (num_envs, task.action_dim), minval=-1, maxval=1)
            out = v_step(jax.random.split(ks, num_envs), state, a)
            fresh = v_reset(jax.random.split(kr, num_envs))
            nxt = jax.tree.map(lambda x, y: jnp.where(
                jnp.reshape(out.done, out.done.shape + (1,) * (x.ndim - 1)), x, y),
                fresh, out.state)
            return nxt, out.done.sum()
        return jax.lax.scan(body, state, jax.random.split(key, steps))[1].sum()

    t0 = time.perf_counter()
    fn = jax.jit(run).lower(jax.random.key(0)).compile()
    compile_s = time.perf_counter() - t0
    fn(jax.random.key(0)).block_until_ready()
    t0 = time.perf_counter()
    fn(jax.random.key(1)).block_until_ready()
    return num_envs * steps / (time.perf_counter() - t0), compile_s


def native_steps_per_s(task, steps: int = 500) -> float:
    sim = task.native()
    sim.reset(jax.jit(task.reset)(jax.random.key(0)))
    zero = np.zeros(task.action_dim)
    t0 = time.perf_counter()
    n = 0
    while n < steps:
        _, done = sim.step(zero)
        n += 1
        if done:
            sim.reset(jax.jit(task.reset)(jax.random.key(n)))
    return n / (time.perf_counter() - t0)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--task", required=True)
    p.add_argument("--full-steps", type=int, default=None)
    p.add_argument("--cascade-steps", type=int, default=None)
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--chunks", type=int, default=None)
    p.add_argument("--raw-steps", type=int, default=100)
    p.add_argument("--policy-dir", default=None)
    p.add_argument("--rollout", action="store_true", help="native rollout of the trained policy")
    p.add_argument("--seconds", type=float, default=None,
                   help="cap full_steps so training should take about this long (from the raw rate)")
    p.add_argument("--json", default=None)
    args = p.parse_args()

    from limen.training.evaluate import evaluate_interface
    from limen.safety.program import Interface
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before this process's JAX work (limen/training/cpu_linalg.py)
    task = load_task(args.task)
    over = {k: v for k, v in (("full_steps", args.full_steps), ("seeds", args.seeds),
                              ("num_envs", args.num_envs), ("chunks", args.chunks),
                              ("cascade_steps", args.cascade_steps)) if v is not None}
    budget = task.budget._replace(**over)
    dev = jax.devices()[0]
    out = {"task": task.name, "device": f"{dev.platform}:{getattr(dev, 'device_kind', '?')}",
           "budget": budget._asdict()}
    print("device", out["device"], flush=True)
    rate, compile_s = raw_mjx(task, budget.num_envs, args.raw_steps)
    out["raw_mjx"] = {"steps_per_s": rate, "compile_s": compile_s, "num_envs": budget.num_envs}
    print(f"raw MJX step: {rate:,.0f} env steps/s at {budget.num_envs} envs "
          f"(compile {compile_s:.1f} s)", flush=True)
    if args.seconds:  # training keeps roughly half the raw simulator rate
        cap = int(0.5 * rate * args.seconds / budget.seeds)
        if cap < budget.full_steps:
            budget = budget._replace(full_steps=cap, cascade_steps=min(budget.cascade_steps, cap))
            out["budget"] = budget._asdict()
            print(f"full_steps capped to {cap:,} per seed for --seconds {args.seconds}")
    out["native_steps_per_s"] = native_steps_per_s(task)
    print(f"native mujoco: {out['native_steps_per_s']:,.0f} control steps/s (1 env)", flush=True)

    iface = Interface(task.default_observation, task.default_reward)
    r = evaluate_interface(task, iface, budget, policy_dir=args.policy_dir,
                           progress=lambda **kw: print("  ", kw, flush=True)).to_json()
    out["train"] = {k: r.get(k) for k in ("ok", "stage", "error", "fitness", "per_seed",
                                          "steps_per_seed", "timings", "obs_dim", "policy")}
    out["curves"] = r.get("curves")
    if r.get("ok"):
        steps = r["steps_per_seed"] * budget.seeds
        out["train"]["env_steps_per_s"] = steps / r["timings"]["run_s"]
        print(f"training: {steps:,} env steps in {r['timings']['run_s']:.1f} s = "
              f"{out['train']['env_steps_per_s']:,.0f} steps/s (compile "
              f"{r['timings']['compile_s']:.1f} s); success {r['fitness']:.3f} per seed "
              f"{r['per_seed']}", flush=True)
        for c in r["curves"]:
            print(f"   {c['steps']:>11,} steps  eval {np.round(c['eval_success'], 3)}  "
                  f"train {np.round(c['train_success'], 3)}  return "
                  f"{np.round(c['train_return'], 2)}  len {np.round(c['eval_length'], 1)}")
    else:
        print("training failed:", r.get("error"), r.get("trace", ""))
    if args.rollout and r.get("policy"):
        from limen.training.policy import load_policy
        from limen.jobs.rollout import rollout
        pol = load_policy(r["policy"])
        t0 = time.perf_counter()
        trajs = [rollout(task, Interface.from_text(pol.interface_source), pol, seed=s)
                 for s in range(5)]
        out["native_rollout"] = {"success": [t.success for t in trajs],
                                 "metric": [t.metric for t in trajs],
                                 "seconds": time.perf_counter() - t0}
        print("native rollouts of the trained policy:", out["native_rollout"], flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
    return 0 if r.get("ok") else 1


if __name__ == "__main__":
    sys.exit(main())
