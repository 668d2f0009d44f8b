"""The ROS path on MuJoCo, learning: the `evolve` node and one `sim` node run an offline
evolution of reacher-reach (the MuJoCo task sized for a CPU) at its own budget, 200k steps
x 3 seeds a candidate. Run seed REACHER_SEED's first child adds the fingertip-to-target
vector to φ and a dense term to R (tests/test_mujoco_cli.py asserts the same proposal from
the CLI), and it learns where the default does not; the sim then rolls the best policy
out in plain MuJoCo, publishes its φ per step on /limen/reacher_reach/obs and writes the
bag that `limen score` re-scores."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")
pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")
pytest.importorskip("mujoco")

from ros_nodes import Nodes  # noqa: E402
from test_mujoco_cli import REACHER_FLOOR, REACHER_SEED  # noqa: E402
from test_ros import Bus  # noqa: E402

TASK, TOPIC = "reacher-reach", "/limen/reacher_reach"
DOMAIN = 140 + os.getpid() % 50


def test_evolve_and_sim_nodes_evolve_reacher_that_learns_and_the_bag_rescores(tmp_path, ros_env):
    from std_msgs.msg import Float32MultiArray

    from limen.robot.bags import read_bag

    nodes, bus = Nodes(ros_env, DOMAIN, tmp_path), Bus(DOMAIN)
    run = tmp_path / "run"
    try:
        bus.listen(f"{TOPIC}/obs", Float32MultiArray)
        # rate: the rollout's steps spread over time, so this subscriber has matched first
        nodes.start("sim", "sim", name="simA", task=TASK, rate=50.0)
        evolve = nodes.start("evolve", "evolve", out=str(run), task=TASK, iterations=1,
                             seed=REACHER_SEED, parallel=1, seconds=800.0, timeout_s=30.0,
                             save_policies=True)
        finished = bus.spin_until(lambda: evolve.poll() is not None, 860)
        assert finished and evolve.returncode == 0, nodes.log("evolve")[-3000:]
        got = bus.got[f"{TOPIC}/obs"]
        bus.spin_until(lambda: False, 1.0)  # the last frames in flight
    finally:
        nodes.close()
        bus.close()

    recs = [json.loads(line) for line in (run / "candidates.jsonl").read_text().splitlines()]
    assert [r["id"] for r in recs] == ["c0000", "c0001"]  # each evaluated once, by the sim
    assert all(r["ok"] and r["evaluated_by"] == "simA" for r in recs)
    assert all(r["stage"] == "full" and r["steps_per_seed"] >= 200_000 for r in recs)
    default, child = recs
    assert child["meta"]["genome"] and child["parent"] == "c0000"  # an offline mutant
    # learning happened over ROS: the edit succeeds where the plain default rarely does
    assert child["fitness"] >= REACHER_FLOOR and child["fitness"] > default["fitness"], (
        default["per_seed"], child["per_seed"])
    rollouts = [json.loads(line) for line in (run / "rollouts.jsonl").read_text().splitlines()]
    assert len(rollouts) == 1 and rollouts[0]["ok"], rollouts
    rollout = rollouts[0]
    assert rollout["candidate"] == "c0001"  # the sim rolled out the policy that learned

    recorded = read_bag(rollout["bag"])
    assert recorded.steps == rollout["steps"] == 100 and recorded.obs.shape[1] == child["obs_dim"]
    # what the sim published is the recorded φ of the best candidate, step by step
    assert got, "nothing arrived on the obs topic"
    published = np.array([m.data for m in got], np.float32)
    assert published.shape[1] == child["obs_dim"] and len(got) <= recorded.steps
    match = [np.abs(recorded.obs - row).max(axis=1).min() for row in published]
    assert max(match) < 1e-6

    out = subprocess.run([sys.executable, "-m", "limen.cli", "score", rollout["bag"],
                          "--interface", str(run / "best_interface.py"), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    score = json.loads(out.stdout)
    assert score["success"] == rollout["success"] and score["steps"] == rollout["steps"]
    assert score["obs_max_abs_diff"] < 1e-5 and score["reward_max_abs_diff"] < 1e-5
