"""Trust on the ROS domain: the ``evolve`` node takes a result only from the node its job
was granted to. The test plays the sim ``simA`` on the bus (claims, is granted c0000),
forges results for it as ``simB`` and for a job never offered; the run directory stays
as it was and the status counts them; then simA's own result finishes the run."""

import json
import os

import pytest

pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")

from ros_nodes import Nodes  # noqa: E402
from test_ros import Bus  # noqa: E402

DOMAIN = 190 + os.getpid() % 40


def test_evolve_node_drops_results_forged_for_another_sims_job(tmp_path, ros_env):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    nodes, bus = Nodes(ros_env, DOMAIN, tmp_path), Bus(DOMAIN)
    latched = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # as the protocol's
    got = {"/limen/candidates": [], "/limen/status": []}
    for topic, msgs in got.items():
        bus.node.create_subscription(String, topic, lambda m, msgs=msgs: msgs.append(
            json.loads(m.data)), latched)
    claims = bus.publisher("/limen/claims", String)
    results = bus.publisher("/limen/results", String, latched)

    def send(pub, **msg):
        pub.publish(String(data=json.dumps(msg)))

    def seen(kind, **fields):
        return any(m["type"] == kind and all(m.get(k) == v for k, v in fields.items())
                   for m in got["/limen/candidates"])

    run = tmp_path / "run"
    try:
        evolve = nodes.start("evolve", "evolve", out=str(run), task="gridworld-easy",
                             iterations=0, rollout=False, timeout_s=120.0)
        assert bus.spin_until(lambda: seen("offer", job="c0000"), 120), nodes.log("evolve")
        for _ in range(20):  # claims are volatile: repeat until the grant comes back
            send(claims, type="claim", job="c0000", node="simA")
            if bus.spin_until(lambda: seen("grant", job="c0000"), 1.0):
                break
        assert seen("grant", job="c0000", node="simA")
        elite = {"ok": True, "stage": "full", "fitness": 1.0, "per_seed": [1.0], "obs_dim": 3,
                 "forged": True}
        send(claims, type="heartbeat", job="c0000", node="simB")
        bus.spin_until(lambda: False, 1.0)
        send(results, type="result", job="c0000", node="simB", result=elite)
        send(results, type="result", job="c0042", node="simA", result=elite)  # never offered
        bus.spin_until(lambda: False, 3.0)
        assert (run / "candidates.jsonl").read_bytes() == b"" and evolve.poll() is None
        assert not (run / "best_interface.py").exists() and not seen("done", job="c0000")
        # simA's own result: what a sim sends when its job raised
        send(results, type="result", job="c0000", node="simA",
             result={"ok": False, "stage": "sim", "error": "RuntimeError: x", "failure": "error"})
        assert bus.spin_until(lambda: evolve.poll() is not None, 60), nodes.log("evolve")
        assert evolve.returncode == 0, nodes.log("evolve")[-3000:]
        (record,) = [json.loads(x) for x in (run / "candidates.jsonl").read_text().splitlines()]
        assert record["evaluated_by"] == "simA" and record["stage"] == "sim"
        assert "forged" not in record and record["id"] == "c0000"
        bus.spin_until(lambda: got["/limen/status"], 5.0)
        status = got["/limen/status"][-1]
        assert status["forged"] == 3 and status["finished"], status
        assert status["last_forged"] == "result for 'c0042' from 'simA': no such job was granted"
    finally:
        nodes.close()
        bus.close()
