"""The ROS 2 bridge end to end: executables resolved as ``ros2 run`` does, separate
processes over loopback DDS. One short gridworld run (evolve + two sims, one killed
mid-candidate) feeds the bag, score, replay and phi tests."""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")
pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")

from ros_nodes import Nodes  # noqa: E402

TASK, TOPIC = "gridworld-easy", "/limen/gridworld_easy"
BUDGET = dict(num_envs=16, num_steps=8, full_steps=256, cascade_steps=256, chunks=1, seeds=1,
              eval_episodes=4, cascade_threshold=0.0)
PPO = "'{\"hidden\": [16], \"update_epochs\": 1, \"num_minibatches\": 2}'"  # YAML string
DOMAIN = 40 + os.getpid() % 50  # one per test session; each test adds its own offset


@pytest.fixture(scope="session")
def run(ros_env, tmp_path_factory):
    base = tmp_path_factory.mktemp("evolve")
    nodes = Nodes(ros_env, DOMAIN, base)
    try:
        nodes.start("simA", "sim", name="simA")
        nodes.start("simB", "sim", name="simB")
        evolve = nodes.start("evolve", "evolve", out=str(base / "run"), task=TASK, iterations=1,
                             parallel=2, timeout_s=4.0, ppo=PPO, **BUDGET)
        nodes.wait_log("simA", "evaluating c", 120)  # simA holds a candidate: kill it
        time.sleep(2)
        nodes.kill("simA")
        t0 = time.monotonic()
        evolve.wait(540)
        seconds = time.monotonic() - t0
        yield {"dir": base / "run", "nodes": nodes, "rc": evolve.returncode, "seconds": seconds}
    finally:
        nodes.close()


def test_two_sims_evaluate_every_candidate_once_when_one_is_killed(run):
    assert run["rc"] == 0, run["nodes"].log("evolve")[-3000:]
    records = [json.loads(line) for line in (run["dir"] / "candidates.jsonl").read_text().splitlines()]
    assert sorted(r["id"] for r in records) == ["c0000", "c0001"]  # each exactly once
    assert all(r["ok"] and r["evaluated_by"] == "simB" for r in records)  # simA died holding one
    assert (run["dir"] / "best_interface.py").is_file()
    assert "reassigning c" in run["nodes"].log("evolve")  # simA's candidate went to simB
    killed = [line for line in run["nodes"].log("simA").splitlines() if "evaluating" in line]
    assert killed and "done" not in run["nodes"].log("simA")
    rollouts = [json.loads(line) for line in (run["dir"] / "rollouts.jsonl").read_text().splitlines()]
    assert len(rollouts) == 1 and rollouts[0]["ok"], rollouts


def _bag(run):
    rollout = json.loads((run["dir"] / "rollouts.jsonl").read_text().splitlines()[0])
    return rollout, rollout["bag"]


def test_bag_is_read_back_by_rosbags_with_types_and_counts(run):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    rollout, bag = _bag(run)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _, data in reader.messages():
            ts.deserialize_cdr(data, conn.msgtype)  # every message decodes
    assert types[f"{TOPIC}/obs"] == "std_msgs/msg/Float32MultiArray"
    assert types[f"{TOPIC}/raw/grid"] == "std_msgs/msg/Int32MultiArray"
    assert types[f"{TOPIC}/reward"] == "std_msgs/msg/Float32"
    steps = rollout["steps"]  # actions; the raw state has one more row, the final state
    assert {t: n for t, n in counts.items() if t.split("/")[-1] in ("obs", "action", "reward")} \
        == {f"{TOPIC}/{k}": steps for k in ("obs", "action", "reward")}
    assert {n for t, n in counts.items() if "/raw/" in t} == {steps + 1} and len(counts) == 8
    meta = (run["dir"] / "bags").glob("*/metadata.yaml")
    text = next(meta).read_text()
    assert "limen.candidate: " + rollout["candidate"] in text and "mcap" in text


def test_limen_score_reproduces_the_reported_success(run):
    rollout, bag = _bag(run)
    out = subprocess.run([sys.executable, "-m", "limen.cli", "score", bag, "--interface",
                          str(run["dir"] / "best_interface.py"), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    score = json.loads(out.stdout)
    assert score["success"] == rollout["success"] and score["steps"] == rollout["steps"]
    assert score["obs_max_abs_diff"] < 1e-5 and score["reward_max_abs_diff"] < 1e-5


class Bus:
    """An in-test node: collects messages on topics, publishes raw CDR or messages."""

    def __init__(self, domain):
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("limen_test_bus", context=self.ctx)
        self.exec = SingleThreadedExecutor(context=self.ctx)
        self.exec.add_node(self.node)
        self.got, self.subs = {}, {}

    def listen(self, topic, cls):
        self.got[topic] = []
        self.subs[topic] = self.node.create_subscription(cls, topic, self.got[topic].append,
                                                         self.qos)

    def matched(self, topics=(), pubs=(), timeout=30):
        """Spin until DDS has matched each listened topic to a publisher and each of
        ``pubs`` to a subscriber: what is sent before that is lost, and discovery now and
        then takes seconds (phi's first 16 of 80 observations were lost in 5 of 13 runs)."""
        return self.spin_until(lambda: all(self.subs[t].get_publisher_count() for t in topics)
                               and all(p.get_subscription_count() for p in pubs), timeout)

    def publisher(self, topic, cls, qos=None):
        return self.node.create_publisher(cls, topic, qos or self.qos)

    def spin_until(self, cond, timeout):
        deadline = time.monotonic() + timeout
        while not cond() and time.monotonic() < deadline:
            self.exec.spin_once(timeout_sec=0.05)
        return cond()

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def bus_nodes(ros_env, tmp_path, request):
    domain = DOMAIN + 100 + len(request.node.name) % 50
    nodes, bus = Nodes(ros_env, domain, tmp_path), Bus(domain)
    yield bus, nodes
    nodes.close()
    bus.close()


def test_phi_fed_by_replay_publishes_the_recorded_vectors(run, bus_nodes):
    from std_msgs.msg import Float32MultiArray

    from limen.rosio.bags import read_bag

    bus, nodes = bus_nodes
    rollout, bag = _bag(run)
    recorded = read_bag(bag)
    bus.listen(f"{TOPIC}/obs", Float32MultiArray)
    phi = nodes.start("phi", "phi", task=TASK, interface=str(run["dir"] / "best_interface.py"),
                      policy=rollout["policy"])
    nodes.wait_log("phi", "raw fields", 120)
    assert bus.matched([f"{TOPIC}/obs"]), "phi's obs publisher never matched"
    nodes.start("replay", "replay", bag=bag, rate=2.0, exclude="obs,action,reward")
    got = bus.got[f"{TOPIC}/obs"]
    assert bus.spin_until(lambda: len(got) >= recorded.steps, 120), (len(got), nodes.log("phi"))
    obs = np.array([m.data for m in got[:recorded.steps]], np.float32)
    np.testing.assert_allclose(obs, recorded.obs, atol=1e-6)
    assert got[0].layout.dim[0].label == "obs" and got[0].layout.dim[0].size == obs.shape[1]
    assert phi.poll() is None


def test_phi_counts_and_drops_malformed_input_and_keeps_running(run, bus_nodes):
    from std_msgs.msg import Float32MultiArray, Int32MultiArray, String

    from limen.rosio.bags import read_bag

    bus, nodes = bus_nodes
    rollout, bag = _bag(run)
    step0 = {k: v[0] for k, v in read_bag(bag).raw.items()}
    bus.listen(f"{TOPIC}/obs", Float32MultiArray)
    bus.listen("/limen/status/phi", String)
    phi = nodes.start("phi", "phi", task=TASK, interface=str(run["dir"] / "best_interface.py"),
                      max_skew_s=0.3, warn_period_s=0.5)
    nodes.wait_log("phi", "raw fields", 120)
    pubs = {k: bus.publisher(f"{TOPIC}/raw/{k}", Int32MultiArray) for k in step0}
    assert bus.matched([f"{TOPIC}/obs", "/limen/status/phi"], pubs.values()), "no discovery"

    def send(name, values):
        pubs[name].publish(Int32MultiArray(data=[int(v) for v in np.ravel(values)]))
        bus.spin_until(lambda: False, 0.02)

    for _ in range(50):  # wrong lengths, on every field
        for name, value in step0.items():
            send(name, list(np.ravel(value)) + [1, 2])
    send("position", step0["position"])  # a lone field that goes stale
    bus.spin_until(lambda: False, 0.6)
    for name, value in step0.items():  # then one good frame
        send(name, value)
    got = bus.got[f"{TOPIC}/obs"]
    assert bus.spin_until(lambda: len(got) >= 1, 30), nodes.log("phi")
    status = bus.got["/limen/status/phi"]
    bus.spin_until(lambda: status and json.loads(status[-1].data)["frames"] >= 1, 5)
    counts = json.loads(status[-1].data)
    assert counts["bad_length"] == 250 and counts["stale"] >= 1 and counts["frames"] == 1
    np.testing.assert_allclose(got[0].data, read_bag(bag).obs[0], atol=1e-6)
    assert "dropped input" in nodes.log("phi") and phi.poll() is None


def test_evolve_and_sim_count_and_drop_malformed_protocol_messages(ros_env, bus_nodes, tmp_path):
    from std_msgs.msg import String

    bus, nodes = bus_nodes
    sim = nodes.start("sim", "sim", name="simX", task="gridworld-medium")  # claims nothing here
    evolve = nodes.start("evolve", "evolve", out=str(tmp_path / "run"), task=TASK,
                         iterations=0, rollout=False, **BUDGET)
    nodes.wait_log("sim", "ready", 120)
    nodes.wait_log("evolve", "run ", 120)
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # as the protocol's
    pubs = {t: bus.publisher(t, String, latched if t != "/limen/claims" else None)
            for t in ("/limen/candidates", "/limen/claims", "/limen/results")}
    time.sleep(1.5)  # discovery
    garbage = ["not json", "[1, 2]", '{"type": "offer", "job": "x"}',  # an offer, no payload
               '{"type": "grant", "job": "x", "payload": 3}', '{"type": "result"}',
               '{"type": "claim", "job": 7}']
    for _ in range(3):
        for topic, pub in pubs.items():
            for g in garbage:
                pub.publish(String(data=g))
        bus.spin_until(lambda: False, 0.2)
    nodes.wait_log("sim", "dropped a malformed message", 30)
    nodes.wait_log("evolve", "dropped a malformed protocol message", 30)
    assert sim.poll() is None and evolve.poll() is None  # both still up


def test_one_sim_with_two_workers_evaluates_every_candidate_once(ros_env, bus_nodes, tmp_path):
    _, nodes = bus_nodes
    nodes.start("sim", "sim", name="simK", workers=2)  # two claimants, two sandboxed workers
    evolve = nodes.start("evolve", "evolve", out=str(tmp_path / "run"), task=TASK, iterations=2,
                         parallel=2, rollout=False, ppo=PPO, **BUDGET)
    evolve.wait(400)
    assert evolve.returncode == 0, nodes.log("evolve")[-3000:]
    records = [json.loads(line) for line in (tmp_path / "run" / "candidates.jsonl").read_text().splitlines()]
    assert sorted(r["id"] for r in records) == ["c0000", "c0001", "c0002"]  # each exactly once
    assert all(r["ok"] for r in records)
    assert {r["evaluated_by"] for r in records} == {"simK/0", "simK/1"}  # both at work
    assert "2 workers" in nodes.log("sim")
