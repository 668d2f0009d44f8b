"""Bags: the sample bag decodes with rosbags and re-scores; the field mapping round-trips."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")

SAMPLES = Path(__file__).resolve().parent.parent / "bags"


@pytest.mark.parametrize("name", ["gridworld-easy-c0000", "go1-push-c0000"])
def test_sample_bag_decodes_and_rescores(name):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from limen.rosio.bags import bag_meta
    from limen.robot.phi import score

    sample = SAMPLES / name
    if name.startswith("go1"):
        pytest.importorskip("mujoco", reason="MuJoCo extra not installed (pip install '.[mujoco]')")
    ts = get_typestore(Stores.ROS2_JAZZY)
    steps = int(bag_meta(sample / "bag")["steps"])
    with Reader(sample / "bag") as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        n = sum(1 for c, _, d in r.messages() if ts.deserialize_cdr(d, c.msgtype) is not None)
        assert n == r.message_count == sum(counts.values())
    for topic, count in counts.items():  # T actions, T+1 raw states
        assert count == (steps if topic.rsplit("/", 1)[-1] in ("obs", "action", "reward")
                         else steps + 1), topic
    out = score(sample / "bag", sample / "policy" / "interface.py")
    assert out["match"] and out["candidate"] == "c0000" and out["steps"] == steps


def test_joint_states_and_float_fields_round_trip(tmp_path):
    from limen.rosio.bags import Trajectory, read_bag, write_bag

    T = 5
    raw = {"qpos": np.random.rand(T, 7), "qvel": np.random.rand(T, 7),
           "target": np.random.rand(T, 3), "phase": np.arange(T, dtype=np.int32)}
    traj = Trajectory(raw, np.random.rand(T, 4).astype(np.float32),
                      np.random.rand(T, 7).astype(np.float32), np.arange(T, dtype=np.float32),
                      True, {"candidate": "c0042"})
    write_bag(tmp_path / "b", traj, "panda-track", dt=0.01)
    back = read_bag(tmp_path / "b")
    for k, v in raw.items():
        np.testing.assert_array_equal(back.raw[k], v)
    np.testing.assert_array_equal(back.action, traj.action)
    assert back.success and back.meta["candidate"] == "c0042" and back.meta["task"] == "panda-track"
