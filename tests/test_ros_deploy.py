"""The deployed loop closed over ROS: the `sim` node in external control steps an episode on
the actions the `phi` node's policy publishes (φ and the NumPy policy from a sample
bundle in bags/), in lockstep or at a control rate, field by field or one raw_frame
message a step; the episode's outcome, actions and per-step observations equal the
offline `limen.jobs.rollout` of the same policy, interface and seed, and the episode's bag
re-scores with `limen score`."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")
pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")

from ros_nodes import Nodes  # noqa: E402

SAMPLES = Path(__file__).resolve().parent.parent / "bags"
DOMAIN = 190 + os.getpid() % 20  # + up to 6 per test: Fast DDS takes ids up to 232


# Go1 on the clock at 10 Hz: its round trips take ~2 ms (p99 under 8), but on 2 cores shared
# with another test file one step once stalled past a 50 ms (20 Hz) deadline.
@pytest.mark.parametrize("bundle,seed,rate,packed", [("gridworld-easy-c0000", 0, 0.0, False),
                                                     ("gridworld-easy-c0000", 0, 20.0, False),
                                                     ("go1-push-c0000", 3, 0.0, False),
                                                     ("go1-push-c0000", 3, 10.0, True)])
def test_sim_phi_and_policy_close_the_loop_as_the_offline_rollout(ros_env, tmp_path, bundle, seed,
                                                                 rate, packed):
    from limen.rosio.bags import read_bag
    from limen.training.policy import load_policy
    from limen.safety.program import Interface
    from limen.jobs.rollout import rollout
    from limen.core.task import load_task

    policy_dir = SAMPLES / bundle / "policy"
    task = load_task(read_bag(SAMPLES / bundle / "bag").meta["task"])
    if task.family == "mujoco":
        pytest.importorskip("mujoco", reason="MuJoCo extra not installed (pip install '.[mujoco]')")
    policy = load_policy(policy_dir)
    offline = rollout(task, Interface.from_text(policy.interface_source), policy, seed=seed)

    nodes = Nodes(ros_env, DOMAIN + len(bundle) % 7, tmp_path)
    iface = str(policy_dir / "interface.py")
    try:
        phi = nodes.start("phi", "phi", task=task.name, interface=iface, policy=str(policy_dir),
                          seed=seed, input="frame" if packed else "fields")
        sim = nodes.start("sim", "sim", control="external", task=task.name, seed=seed,
                          out=str(tmp_path), interface=iface, rate=rate,  # 0: lockstep
                          raw_frame=packed)
        sim.wait(240)
        assert sim.returncode == 0, nodes.log("sim")[-3000:]
        assert phi.poll() is None, nodes.log("phi")[-3000:]
    finally:
        nodes.close()
    episode = json.loads((tmp_path / f"episode-{seed}.json").read_text())
    assert episode["steps"] == len(offline.action) and episode["success"] == offline.success
    assert episode["missed"] == 0 and episode["obs_received"] == episode["steps"], \
        {k: episode[k] for k in ("missed", "obs_received", "steps", "round_trip_ms")}
    assert 0 < episode["round_trip_ms"]["p50"] <= episode["round_trip_ms"]["max"]
    np.testing.assert_array_equal(np.asarray(episode["action"]).reshape(offline.action.shape),
                                  offline.action)
    live = read_bag(episode["bag"])  # the sim's record: its raw states, φ as published
    np.testing.assert_array_equal(live.obs, offline.obs)
    for k, v in offline.raw.items():
        np.testing.assert_allclose(live.raw[k], v, err_msg=k)
    np.testing.assert_allclose(live.reward, offline.reward, atol=1e-6)
    out = subprocess.run([sys.executable, "-m", "limen.cli", "score", episode["bag"],
                          "--interface", iface, "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    score = json.loads(out.stdout)
    assert score["match"] and score["success"] == offline.success
