"""The ROS path on MuJoCo: the `evolve` node and one `sim` node run an offline evolution
on go1-push (2 candidates at a CPU-sized budget); the sim rolls the best policy out in
plain MuJoCo, publishes its φ per step on /limen/go1_push/obs and writes the bag that
`limen score` re-scores. Budget and XLA flags are test_mujoco_cli's, so the candidates'
graphs come from the XLA cache that test filled (the same seed proposes the same child).
At this budget both candidates score 0 and the earlier one (the default) wins the tie,
so the rollout is of c0000's φ; the evolved c0001 goes through the same sim path."""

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
from test_mujoco_cli import CPU_XLA_FLAGS, GO1_BUDGET  # noqa: E402
from test_ros import Bus  # noqa: E402

TASK, TOPIC = "go1-push", "/limen/go1_push"
DOMAIN = 140 + os.getpid() % 50


def test_evolve_and_sim_nodes_evolve_go1_and_the_bag_rescores(tmp_path, ros_env):
    from std_msgs.msg import Float32MultiArray

    from limen.robot.bags import read_bag

    env = {**ros_env, "XLA_FLAGS": f"{CPU_XLA_FLAGS} {ros_env.get('XLA_FLAGS', '')}".strip()}
    nodes, bus = Nodes(env, DOMAIN, tmp_path), Bus(DOMAIN)
    run = tmp_path / "run"
    try:
        bus.listen(f"{TOPIC}/obs", Float32MultiArray)
        # rate: the rollout's steps spread over time, so this subscriber has matched first
        nodes.start("sim", "sim", name="simA", task=TASK, rate=50.0)
        evolve = nodes.start("evolve", "evolve", out=str(run), task=TASK, iterations=1,
                             parallel=1, seconds=600.0, timeout_s=30.0, **GO1_BUDGET)
        finished = bus.spin_until(lambda: evolve.poll() is not None, 840)
        assert finished and evolve.returncode == 0, nodes.log("evolve")[-3000:]
        got = bus.got[f"{TOPIC}/obs"]
        bus.spin_until(lambda: False, 1.0)  # the last frames in flight
    finally:
        nodes.close()
        bus.close()

    recs = [json.loads(line) for line in (run / "candidates.jsonl").read_text().splitlines()]
    assert [r["id"] for r in recs] == ["c0000", "c0001"]  # each evaluated once, by the sim
    assert all(r["ok"] and r["evaluated_by"] == "simA" for r in recs)
    assert recs[1]["meta"]["genome"] and recs[1]["parent"] == "c0000"  # an offline mutant
    rollouts = [json.loads(line) for line in (run / "rollouts.jsonl").read_text().splitlines()]
    assert len(rollouts) == 1 and rollouts[0]["ok"], rollouts
    rollout = rollouts[0]
    best = next(r for r in recs if r["id"] == rollout["candidate"])

    recorded = read_bag(rollout["bag"])
    assert recorded.steps == rollout["steps"] and recorded.obs.shape[1] == best["obs_dim"]
    # what the sim published is the recorded φ of the best candidate, step by step
    assert got, "nothing arrived on the obs topic"
    published = np.array([m.data for m in got], np.float32)
    assert published.shape[1] == best["obs_dim"] and len(got) <= recorded.steps
    match = [np.abs(recorded.obs - row).max(axis=1).min() for row in published]
    assert max(match) < 1e-6

    out = subprocess.run([sys.executable, "-m", "limen.cli", "score", rollout["bag"],
                          "--interface", str(run / "best_interface.py"), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    score = json.loads(out.stdout)
    assert score["success"] == rollout["success"] and score["steps"] == rollout["steps"]
    assert score["obs_max_abs_diff"] < 1e-5 and score["reward_max_abs_diff"] < 1e-5
