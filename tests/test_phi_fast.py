"""Robot-side φ fast path: frames assembled by step stamp, φ compiled ahead of time for
one frame's packed buffers, equal to the jitted φ the rollouts and `limen score` use."""

from pathlib import Path

import numpy as np
import pytest

from limen.robot.phi import FrameAssembler, FrameLayout
from limen.rosio.stamps import stamp_label, stamp_of

SAMPLES = Path(__file__).resolve().parent.parent / "bags"
FIELDS = {"qpos": ((3,), np.dtype("float64")), "step": ((), np.dtype("int32")),
          "grid": ((2, 2), np.dtype("uint8"))}


def test_stamped_frames_never_mix_two_steps():
    f = FrameAssembler(FIELDS, max_skew_s=5.0)
    # step 10's qpos and step 11's qpos, grid and step arrive interleaved
    assert f.add("qpos", [1, 1, 1], 0.0, stamp=10) == (None, None)
    assert f.add("qpos", [2, 2, 2], 0.0, stamp=11) == (None, None)
    assert f.add("step", [10], 0.0, stamp=10) == (None, None)
    assert f.add("grid", [1, 2, 3, 4], 0.0, stamp=11) == (None, None)
    frame, why = f.add("step", [11], 0.0, stamp=11)
    assert why is None and frame.stamp == 11
    assert frame["qpos"].tolist() == [2, 2, 2] and int(frame["step"]) == 11
    assert frame["grid"].tolist() == [[1, 2], [3, 4]] and frame["grid"].dtype == np.uint8
    assert f.counts["incomplete"] == 1  # step 10 can no longer finish: dropped
    assert f.add("grid", [0, 0, 0, 0], 0.0, stamp=10)[1].startswith("grid: late")
    assert f.add("grid", [0, 0, 0, 0], 0.0, stamp=11)[1].startswith("grid: late")
    assert f.counts["late"] == 2 and f.counts["frames"] == 1 and not f.pending


def test_stamped_frames_of_unfinished_steps_are_bounded_and_expire():
    f = FrameAssembler(FIELDS, max_skew_s=0.5)
    for s in range(40):  # only qpos ever arrives: at most MAX_PENDING steps wait
        f.add("qpos", [s, s, s], 0.001 * s, stamp=s)
    assert len(f.pending) == FrameAssembler.MAX_PENDING
    assert f.counts["incomplete"] == 40 - FrameAssembler.MAX_PENDING
    frame, why = f.add("step", [1], 10.0, stamp=99)  # everything else is now stale
    assert frame is None and why.startswith("stale") and list(f.pending) == [99]


def test_whole_frames_keep_the_order_of_assembled_ones():
    f = FrameAssembler(FIELDS)
    bufs = f.layout.pack({"qpos": [1, 2, 3], "step": 5, "grid": [[1, 2], [3, 4]]})
    frame, why = f.add_frame(bufs, 5)
    assert why is None and frame.stamp == 5 and frame["qpos"].tolist() == [1, 2, 3]
    assert f.add_frame(bufs, 5) == (None, "raw_frame: late (stamp 5, last frame 5)")
    assert f.add("step", [4], 0.0, stamp=4)[1] == "step: late (stamp 4, last frame 5)"
    assert f.counts["frames"] == 1 and f.counts["late"] == 2


def test_stamp_labels_round_trip():
    assert stamp_of(["grid.0", "grid.1", stamp_label(1_700_000_000_050_000_000)]) == \
        1_700_000_000_050_000_000
    assert len(stamp_label(5)) == len(stamp_label(2**62))  # fixed width
    assert stamp_of(["obs"]) is None and stamp_of([]) is None and stamp_of(["stamp:x"]) is None


def test_layout_packs_one_buffer_per_dtype():
    layout = FrameLayout(FIELDS)
    assert [d.name for d in layout.dtypes] == ["float64", "int32", "uint8"]
    raw = {"qpos": np.arange(3.0), "step": np.int32(7), "grid": np.eye(2, dtype=np.uint8)}
    back = layout.unpack(layout.pack(raw))
    assert all(np.array_equal(back[k], v) for k, v in raw.items())


@pytest.mark.parametrize("name", ["gridworld-easy-c0000", "go1-push-c0000"])
def test_compiled_phi_equals_the_jitted_phi_on_recorded_states(name):
    from limen.rosio.bags import read_bag
    from limen.robot.phi import FramePhi, load_interface
    from limen.core.task import load_task

    if name.startswith("go1"):
        pytest.importorskip("mujoco", reason="MuJoCo extra not installed (pip install '.[mujoco]')")
    sample = SAMPLES / name
    traj = read_bag(sample / "bag")
    task = load_task(traj.meta["task"])
    iface = sample / "policy" / "interface.py"
    phi = FramePhi(iface, task)
    observe = load_interface(iface, task)[0]
    for t in range(0, traj.steps, max(1, traj.steps // 8)):
        raw = {k: v[t] for k, v in traj.raw.items()}
        np.testing.assert_array_equal(phi.raw(raw), observe(raw))
        np.testing.assert_allclose(phi.raw(raw), traj.obs[t], atol=1e-6)
    assert phi.obs_dim == traj.obs.shape[1]
    wrong = [b.astype(np.float16) for b in phi.layout.pack(raw)]
    with pytest.raises(Exception):  # compiled for one frame layout: no silent recompile
        phi(wrong)


def test_stamped_cdr_decodes_with_rosbags_and_our_reader():
    from rosbags.typesys import Stores, get_typestore

    from limen.rosio import cdr, cdr_decode

    ts = get_typestore(Stores.ROS2_JAZZY)
    for value, dtype, wire, mt in [(np.arange(8).reshape(2, 2, 2), np.int32, "i", "Int32"),
                                   (np.float64(3.5), np.float64, "d", "Float64"),
                                   (np.arange(5.0), np.float32, "f", "Float32")]:
        for stamp in (None, 1_700_000_000_123_456_789):
            b = cdr.multiarray("x", value, dtype, stamp)
            msg = ts.deserialize_cdr(b, f"std_msgs/msg/{mt}MultiArray")
            labels = [d.label for d in msg.layout.dim]
            assert stamp_of(labels) == stamp
            assert bytes(ts.serialize_cdr(msg, f"std_msgs/msg/{mt}MultiArray")) == b
            data, got = cdr_decode.multiarray(b, wire)
            assert got == stamp and np.array_equal(data, np.ravel(value).astype(dtype))
    js = cdr.joint_state(5 * 10**9 + 3, ["a", "bc"], np.array([1.0, 2.0]), np.array([3.0, 4.0]))
    pos, vel, stamp = cdr_decode.joint_state(js)
    assert pos.tolist() == [1, 2] and vel.tolist() == [3, 4] and stamp == 5 * 10**9 + 3
    for bad in (b"", b"\x00\x01\x00\x00\x05", js[:20], b"\x07\x07\x00\x00" + js[4:]):
        with pytest.raises(ValueError):
            cdr_decode.joint_state(bad)


def test_raw_frame_round_trips_and_refuses_other_frames():
    from limen.rosio import raw_frame

    layout = FrameLayout(FIELDS)
    raw = {"qpos": np.array([1.5, -2.0, 3.0]), "step": np.int32(7),
           "grid": np.array([[1, 2], [3, 255]], np.uint8)}
    reader = raw_frame.FrameReader(layout)
    bufs, stamp = reader.read(raw_frame.encode(layout, raw, 1_700_000_000_000_000_123))
    assert stamp == 1_700_000_000_000_000_123
    assert all(np.array_equal(layout.unpack(bufs)[k], v) for k, v in raw.items())
    with pytest.raises(ValueError, match="NaN or inf in qpos"):
        reader.read(raw_frame.encode(layout, {**raw, "qpos": np.array([1.0, np.nan, 0])}, 1))
    other = FrameLayout({**FIELDS, "step": ((2,), np.dtype("int32"))})
    with pytest.raises(ValueError, match="not this task's raw frame"):
        reader.read(raw_frame.encode(other, {**raw, "step": np.arange(2)}, 1))
    with pytest.raises(ValueError):
        reader.read(b"\x00\x01\x00\x00")


def test_a_publisher_clock_that_restarts_is_followed_not_dropped_forever():
    f = FrameAssembler({"step": ((), np.dtype("int32"))})
    assert f.add("step", [1], 0.0, stamp=50 * 10**9)[0].stamp == 50 * 10**9
    assert f.add("step", [2], 0.0, stamp=50 * 10**9 - 10**6)[1].startswith("step: late")
    frame, _ = f.add("step", [3], 0.0, stamp=10**6)  # sim time from 0 again: a new run
    assert frame.stamp == 10**6 and f.counts["clock_reset"] == 1 and f.counts["late"] == 1
