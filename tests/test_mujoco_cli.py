"""`limen evolve --mutator offline` on a MuJoCo task from the command line on the CPU, learning.

The run is on reacher-reach (tasks/reacher_reach.py), the MuJoCo task sized for a CPU: at
its own budget (200k steps x 3 seeds) a candidate trains in 15-30 s and compiles in
about 100 s on 2 shared cores, and a good interface learns (results/mujoco-cpu). The
default's sparse reward on raw joint angles almost never succeeds there; run seed
REACHER_SEED's first child adds the fingertip-to-target vector to φ and a dense kernel
to R, so the test sees an offline edit that learns. XLA's cheap CPU compile
(--xla_backend_optimization_level=0) is not used here: it makes the MJX step 13x slower
to run.

The second test runs the same evolution through the ROS nodes (the `evolve` node and one
`sim` node), which roll the best policy out, publish its φ and write the bag that `limen
score` re-scores. It sits in this file so that it runs after the first, in the same
pytest worker: its compiles come from the XLA cache the first one filled (90 s against
129 s alone).
"""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import numpy as np  # noqa: E402

REACHER_SEED = 197  # its iteration-1 proposal: +reward wide, +obs to_target
REACHER_FLOOR = 0.2  # measured: the child 0.474 (seeds 0.50, 0.45, 0.47), the default 0.0


def test_offline_evolution_of_reacher_from_the_cli_learns(tmp_path):
    out = tmp_path / "reacher"
    r = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--task", "reacher-reach",
                        "--mutator", "offline", "--iterations", "1", "--seconds", "800",
                        "--seed", str(REACHER_SEED), "--out", str(out), "--save-policies"],
                       env={**os.environ, "PYTHONUNBUFFERED": "1"}, capture_output=True,
                       text=True, timeout=840)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    recs = [json.loads(line) for line in (out / "candidates.jsonl").read_text().splitlines()]
    assert [x["id"] for x in recs] == ["c0000", "c0001"]
    assert all(x["ok"] and x["stage"] == "full" and x["steps_per_seed"] >= 200_000 for x in recs)
    default, child = recs
    genome = child["meta"]["genome"]  # an offline edit of the default genome, recorded
    assert child["parent"] == "c0000" and child["note"] and child["meta"]["ops"]
    from limen_tasks.reacher_reach import OFFLINE
    assert genome != OFFLINE["default"]
    assert "to_target" in genome["obs"] and "wide" in genome["reward"], (
        f"seed {REACHER_SEED}'s first proposal changed ({child['note']}): pick a seed whose "
        "first child adds to_target and a dense term (tests assume the offline mutator's rng)")
    assert "from the genome" in (out / "code" / "c0001.py").read_text()
    assert (out / "best_interface.py").is_file() and "best success" in r.stdout
    # learning happened: the edit succeeds where the plain default rarely does
    per_seed = (default["per_seed"], child["per_seed"])
    assert child["fitness"] >= REACHER_FLOOR and child["fitness"] > default["fitness"], per_seed
    # --save-policies kept each candidate's best seed; one rolls out in native MuJoCo
    assert sorted(p.name for p in (out / "policies").iterdir()) == ["c0000", "c0001"]
    moved = subprocess.run([sys.executable, "-m", "limen.cli", "transfer",
                            str(out / "policies" / "c0001"), "--episodes", "2", "--json"],
                           capture_output=True, text=True, timeout=300)
    assert moved.returncode == 0, moved.stderr[-2000:]
    moved = json.loads(moved.stdout)
    assert moved["task"] == "reacher-reach" and moved["observe"] == "sim"
    assert moved["episodes"] == 2 and moved["mjx_success"] == max(child["per_seed"])
    # kept in the bundle; show and report put it beside the candidate's MJX success
    kept = json.loads((out / "policies" / "c0001" / "transfer.json").read_text())
    assert kept["success"] == moved["success"] and kept["episodes"] == 2
    show = subprocess.run([sys.executable, "-m", "limen.cli", "show", str(out)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "COLUMNS": "200"})
    assert f"(native {moved['success']:.2f})" in show.stdout, show.stdout[-3000:]
    from limen.report.page import build
    page = build([out])
    assert "Native MuJoCo transfer" in page, page[-2000:]
    assert (f"transfer to native MuJoCo (sim mode): MJX {moved['mjx_success']:.3f}, native "
            f"{moved['success']:.3f}") in page and "over 2 episodes" in page  # under the best


TASK, TOPIC = "reacher-reach", "/limen/reacher_reach"
DOMAIN = 140 + os.getpid() % 50


@pytest.fixture
def ros(request):
    """The ROS environment, or a skip where the ROS wheels are not installed (the CLI test
    above runs without them)."""
    pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")
    pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")
    return request.getfixturevalue("ros_env")


def test_evolve_and_sim_nodes_evolve_reacher_that_learns_and_the_bag_rescores(tmp_path, ros):
    from ros_nodes import Nodes
    from std_msgs.msg import Float32MultiArray
    from test_ros import Bus

    from limen.rosio.bags import read_bag

    nodes, bus = Nodes(ros, DOMAIN, tmp_path), Bus(DOMAIN)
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
