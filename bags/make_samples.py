"""Writes the sample bags with the sim node's own rollout function (limen.jobs.sim.rollout):
train the task's default interface, roll out one episode, write the rosbag2 bag.

    python bags/make_samples.py            # from the repository root
"""

import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SAMPLES = {  # task -> budget overrides: Easy learns in 500 k steps; Go1 is CPU-sized only
    "gridworld-easy": {"full_steps": 524288, "cascade_steps": 524288, "chunks": 4, "seeds": 1,
                       "cascade_threshold": 0.0},
    "go1-push": {"num_envs": 16, "num_steps": 8, "full_steps": 256, "cascade_steps": 256,
                 "chunks": 1, "seeds": 1, "eval_episodes": 2, "cascade_threshold": 0.0},
}


def main(names):
    from limen.safety.sandbox import Limits, Worker
    from limen.jobs.sim import rollout
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # before this process's JAX work (limen/training/cpu_linalg.py)
    for name in names or SAMPLES:
        task = load_task(name)
        out = HERE / f"{name}-c0000"
        with tempfile.TemporaryDirectory() as tmp, Worker(Limits(1800, 12000)) as worker:
            payload = {"id": "c0000", "task": name, "observation": task.default_observation,
                       "reward": task.default_reward, "budget": SAMPLES[name], "ppo": {},
                       "seed": 0, "fitness": ""}
            result = rollout(payload, worker, out_dir=tmp)
            if not result["ok"]:
                sys.exit(f"{name}: {result['error']}")
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
            shutil.copytree(result["bag"], out / "bag")
            shutil.copytree(result["policy"], out / "policy")
        print(f"{name}: {result['steps']} steps, success {result['success']} -> {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
