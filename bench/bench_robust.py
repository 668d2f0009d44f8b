"""What `--fitness robust` costs per archive entrant, measured in one run, in one worker.

Where the learning rate does not anneal (Go1, Panda; here forced for any task), the
worker goes on from the 1x runners to 2x in the same job. Before, the 2x trained from the
start in a second job. Both are timed as the evolution loop runs them (a sandboxed
worker, `limen.jobs.evaluate:evaluate_job`), after one warm-up job that fills the compile cache,
so neither pays a cold compile the other does not; the 2x results must agree.

    python bench/bench_robust.py --task gridworld-easy --full-steps 262144 --seeds 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def main() -> None:
    from limen.core.settings import ROBUST_FACTOR, Settings
    from limen.evolution.evolve import Evolution
    from limen.jobs.evaluate import run_job
    from limen.core.store import RunStore

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="gridworld-easy")
    p.add_argument("--full-steps", type=int, default=None)
    p.add_argument("--cascade-steps", type=int, default=None)
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--seconds", type=float, default=3000)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    budget = {k: v for k, v in (("full_steps", a.full_steps), ("seeds", a.seeds),
                                ("cascade_steps", a.cascade_steps), ("num_envs", a.num_envs))
              if v is not None}
    budget["cascade_threshold"] = 0.0  # every job trains the whole budget
    settings = Settings(task=a.task, budget=budget, ppo={"anneal_lr": False},
                        seconds=a.seconds, memory_mb=16000, fitness="robust")
    evo = Evolution(settings, RunStore(Path(tempfile.mkdtemp()) / "run"))
    t = evo.task
    record = {"id": "default", "observation": t.default_observation, "reward": t.default_reward}
    twice = settings.budget_on(t).longer(ROBUST_FACTOR)._asdict()
    job = evo.job(record)  # the archive is empty: the default enters, so the job goes on

    def timed(**kw):
        t0 = time.perf_counter()
        out = run_job(evo.worker, replace(job, **kw)).to_json()
        if not out.get("ok"):
            sys.exit(f"error: a job failed at {out.get('stage')}: {out.get('error')}")
        return out, time.perf_counter() - t0

    try:
        timed(longer=None)  # warm-up: the worker starts and the compile cache fills
        one, s_one = timed(longer=None)
        two, s_two = timed(budget=twice, longer=None)
        went_on, s_on = timed()
    finally:
        evo.worker.close()
    c = went_on.get("continued") or {}
    if not c.get("ok"):
        sys.exit(f"error: the job did not go on to 2x: {c.get('error') or 'no continued'}")
    same = c["per_seed"] == two["per_seed"] and went_on["per_seed"] == one["per_seed"]
    out = {"task": a.task, "budget": budget, "device": _device(),
           "from_start_s": s_one + s_two, "one_job_s": s_on,
           "ratio": s_on / (s_one + s_two), "same_results": same,
           "fitness_1x": one["fitness"], "fitness_2x": two["fitness"],
           "fitness_2x_went_on": c["fitness"]}
    print(f"{a.task} on {out['device']}: robust 2x from the start {s_one:.1f} s + {s_two:.1f} s"
          f" = {s_one + s_two:.1f} s; going on in one job {s_on:.1f} s; ratio {out['ratio']:.2f}")
    print(f"success 1x {one['fitness']:.3f}, 2x {two['fitness']:.3f}, 2x gone on "
          f"{c['fitness']:.3f}; per-seed results the same: {same}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))


def _device() -> str:
    import jax
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '?')}"


if __name__ == "__main__":
    main()
