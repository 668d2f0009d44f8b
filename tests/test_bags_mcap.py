"""Every kind of bag LIMEN writes, read with the official MCAP reader (``mcap`` +
``mcap_ros2``, not ``rosbags``, which writes them): schemas, encodings, message counts,
stamps and decoded values equal to the trajectory written; and our own CDR bytes equal
to what ``rosbags`` serializes."""

from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")
pytest.importorskip("mcap_ros2", reason="mcap-ros2-support not installed (pip install '.[ros]')")

from limen.rosio.bags import (JOINT_FIELDS, Trajectory, bag_meta, raw_field_topic,  # noqa: E402
                        raw_msgtype, read_bag, topic, write_bag)

SAMPLES = Path(__file__).resolve().parent.parent / "bags"
F32A = "std_msgs/msg/Float32MultiArray"


def official(bag: Path) -> tuple[dict, dict]:
    """topic -> (schema name, [(log time, decoded message)]), and the summary's counts."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (path,) = bag.glob("*.mcap")
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
            assert message.publish_time == message.log_time
            out.setdefault(channel.topic, (schema.name, []))[1].append((message.log_time, msg))
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    return out, counts


def expected(traj: Trajectory, task: str) -> dict:
    """topic -> (msgtype, one value per message) as limen.rosio.bags maps a trajectory."""
    exp = {}
    if "qpos" in traj.raw:
        qvel = traj.raw.get("qvel", np.zeros((len(traj.raw["qpos"]), 0)))
        exp[topic(task, "joint_states")] = ("sensor_msgs/msg/JointState",
                                           list(zip(traj.raw["qpos"], qvel)))
    for name, v in traj.raw.items():
        if name not in JOINT_FIELDS:
            exp[raw_field_topic(task, name)] = (raw_msgtype(v.dtype), list(v))
    exp[topic(task, "obs")] = (F32A, list(traj.obs))
    exp[topic(task, "action")] = (F32A, [np.reshape(a, -1) for a in traj.action])
    exp[topic(task, "reward")] = ("std_msgs/msg/Float32", list(traj.reward))
    return exp


def check_array(msg, value, label, dtype):
    shape = np.shape(value)
    assert [d.size for d in msg.layout.dim] == list(shape) and msg.layout.data_offset == 0
    assert [d.label for d in msg.layout.dim] == (
        [label] if len(shape) == 1 else [f"{label}.{i}" for i in range(len(shape))])
    assert [d.stride for d in msg.layout.dim] == [int(np.prod(shape[i:])) for i in
                                                   range(len(shape))]
    np.testing.assert_array_equal(np.asarray(msg.data).reshape(shape),
                                  np.asarray(value).astype(dtype), err_msg=label)


def check_bag(bag: Path, traj: Trajectory, task: str, joint_names=None):
    got, counts = official(bag)
    exp = expected(traj, task)
    meta = bag_meta(bag)
    start, dt = min(t for _, ms in got.values() for t, _ in ms), float(meta["dt"])
    assert sorted(got) == sorted(exp)
    for tp, (msgtype, values) in exp.items():
        schema, msgs = got[tp]
        assert schema == msgtype, tp
        name = tp.rsplit("/", 1)[-1]  # T actions, T+1 raw states
        rows = traj.steps if name in ("obs", "action", "reward") else traj.steps + 1
        assert counts[tp] == len(msgs) == len(values) == rows, tp
        for i, ((stamp, msg), value) in enumerate(zip(msgs, values)):
            assert stamp == start + int(round(i * dt * 1e9)), tp
            if msgtype == "sensor_msgs/msg/JointState":
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
                assert msg.name == (joint_names or [f"q{j}" for j in range(len(value[0]))])
                np.testing.assert_array_equal(msg.position, value[0])
                np.testing.assert_array_equal(msg.velocity, value[1])
                assert list(msg.effort) == []
            elif msgtype == "std_msgs/msg/Float32":
                assert msg.data == float(np.float32(value))
            else:
                check_array(msg, value, name, np.float32 if msgtype == F32A else
                            np.float64 if "Float64" in msgtype else np.int32)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == sum(counts.values())
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in info["topics_with_message_count"]} == counts


def rosbags_bytes(bag: Path) -> dict:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        return {(c.topic, t): (c.msgtype, bytes(d)) for c, t, d in r.messages()}


@pytest.mark.parametrize("name", ["gridworld-easy-c0000", "go1-push-c0000"])
def test_sample_bag_and_a_fresh_copy_read_with_the_official_reader(name, tmp_path):
    from rosbags.typesys import Stores, get_typestore

    sample = SAMPLES / name / "bag"
    traj, meta = read_bag(sample), bag_meta(sample)
    check_bag(sample, traj, meta["task"])
    assert sum(len(ms) for _, ms in official(sample)[0].values()) == {
        "gridworld-easy-c0000": 69, "go1-push-c0000": 1779}[name]
    # Written again by today's writer, with the sample's stamps: the same bytes, message
    # for message, as the sample (CDR from rosbags' serializer when it was made).
    start = min(t for _, t in rosbags_bytes(sample))
    fresh = write_bag(tmp_path / "bag", traj, meta["task"], dt=float(meta["dt"]),
                      start_ns=start)
    check_bag(fresh, traj, meta["task"])
    assert rosbags_bytes(fresh) == rosbags_bytes(sample)
    ts = get_typestore(Stores.ROS2_JAZZY)
    for msgtype, data in rosbags_bytes(fresh).values():
        assert bytes(ts.serialize_cdr(ts.deserialize_cdr(data, msgtype), msgtype)) == data


def test_fresh_bag_of_every_field_kind(tmp_path):
    """Joint states with names, 2-d and scalar float fields, int and bool fields, an empty
    field, a continuous action; then a discrete-action bag without joints or qvel."""
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(0)
    T = 6
    raw = {"qpos": rng.normal(size=(T + 1, 3)), "qvel": rng.normal(size=(T + 1, 3)),
           "xmat": rng.normal(size=(T + 1, 3, 3)), "height": rng.normal(size=T + 1),
           "step": np.arange(T + 1, dtype=np.int32), "contact": rng.random((T + 1, 4)) > 0.5,
           "none": np.zeros((T + 1, 0))}
    traj = Trajectory(raw, rng.normal(size=(T, 5)).astype(np.float32),
                      rng.normal(size=(T, 2)).astype(np.float32),
                      rng.normal(size=T).astype(np.float32), True, {"candidate": "c0007"})
    names = ["hip", "knee", "ankle"]
    check_bag(write_bag(tmp_path / "a", traj, "go1-push", dt=0.02, joint_names=names),
              traj, "go1-push", names)
    grid = Trajectory({"grid": rng.integers(0, 9, (T + 1, 5, 5, 2)).astype(np.uint8),
                       "qpos": rng.normal(size=(T + 1, 2))},
                      np.zeros((T, 0), np.float32), np.arange(T) % 3,
                      np.zeros(T, np.float32), False)
    check_bag(write_bag(tmp_path / "b", grid, "gridworld-easy", dt=0.05), grid, "gridworld-easy")
    ts = get_typestore(Stores.ROS2_JAZZY)
    for bag in (tmp_path / "a", tmp_path / "b"):
        for msgtype, data in rosbags_bytes(bag).values():
            assert bytes(ts.serialize_cdr(ts.deserialize_cdr(data, msgtype), msgtype)) == data
