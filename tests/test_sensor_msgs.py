"""Sensor messages: the three tasks' SENSOR_MESSAGES encode byte for byte as rosbags
serializes the same ROS 2 messages, and decode rosbags' bytes back into the readings."""

import math

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")

from rosbags.typesys import Stores, get_typestore  # noqa: E402

from limen.rosio.sensor_msgs import SensorMessages, full_type  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
START = 1_700_000_000_123_456_789
STAMP = START + 2_500_000_000


def _task(name):
    import importlib

    return importlib.import_module(f"limen_tasks.{name}")


def _readings(sensors, rng):
    out = {}
    for name, s in sensors.items():
        # float32 as a JAX simulator reads them; yaw within (-pi, pi) so it decodes back
        v = rng.uniform(-3.0, 3.0, s.shape).astype(np.float32)
        out[name] = v
    return out


def _header(stamp_ns, frame_id):
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9),
        frame_id=frame_id)


def _vec(v, kind="geometry_msgs/msg/Vector3"):
    v = np.zeros(3) if v is None else np.asarray(v, np.float64)
    return T[kind](x=float(v[0]), y=float(v[1]), z=float(v[2]) if v.size > 2 else 0.0)


def _diag(n, values):
    c = np.zeros(n * n)
    for i, v in values.items():
        c[i * (n + 1)] = v
    return c


def _reference(ros_type, fields, r, sensors, stamp_ns):
    """The message as rosbags builds it, written out from the field rules independently."""
    get = {k: np.asarray(r[s], np.float64) for k, s in fields.items() if k != "clock"}
    var = {k: sensors[s].noise ** 2 for k, s in fields.items() if k != "clock"}
    if ros_type == "sensor_msgs/JointState":
        n = next(v.size for v in get.values())
        return T["sensor_msgs/msg/JointState"](
            header=_header(stamp_ns, ""), name=[f"j{i}" for i in range(n)],
            **{k: get.get(k, np.zeros(0)) for k in ("position", "velocity", "effort")})
    if ros_type == "sensor_msgs/Imu":
        acc, acc_var = get.get("linear_acceleration"), var.get("linear_acceleration")
        if "gravity" in get:  # the accelerometer at rest: -g x the direction
            acc, acc_var = -9.81 * get["gravity"], (9.81 * sensors[fields["gravity"]].noise) ** 2

        def cov(v):  # REP 145: covariance[0] = -1 is "not provided"
            return np.array([-1.0] + [0] * 8) if v is None else _diag(3, dict.fromkeys(range(3), v))

        return T["sensor_msgs/msg/Imu"](
            header=_header(stamp_ns, "imu_link"),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.array([-1.0] + [0] * 8),
            angular_velocity=_vec(get.get("angular_velocity")),
            angular_velocity_covariance=cov(var.get("angular_velocity")),
            linear_acceleration=_vec(acc), linear_acceleration_covariance=cov(acc_var))
    if ros_type == "nav_msgs/Odometry":
        yaw = float(get["yaw"])
        pose = T["geometry_msgs/msg/Pose"](
            position=_vec(get["position_xy"], "geometry_msgs/msg/Point"),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                          w=math.cos(yaw / 2)))
        twist = T["geometry_msgs/msg/Twist"](linear=_vec(get["linear_velocity"]),
                                             angular=_vec(None))
        pv, tv = var["position_xy"], var["linear_velocity"]
        return T["nav_msgs/msg/Odometry"](
            header=_header(stamp_ns, "odom"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose, covariance=_diag(6, {0: pv, 1: pv, 5: var["yaw"]})),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=twist, covariance=_diag(6, {0: tv, 1: tv, 2: tv})))
    if ros_type == "geometry_msgs/PointStamped":
        return T["geometry_msgs/msg/PointStamped"](
            header=_header(stamp_ns, "world"), point=_vec(get["point"], "geometry_msgs/msg/Point"))
    assert ros_type == "geometry_msgs/Vector3Stamped"
    return T["geometry_msgs/msg/Vector3Stamped"](header=_header(stamp_ns, "world"),
                                                 vector=_vec(get["vector"]))


def _close(got, want, key):
    want = np.asarray(want, np.float64)
    assert got.dtype == np.float64 and got.shape == want.shape, key
    if key == "yaw":
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    elif key == "gravity":
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("task", ["go1_push", "panda_track", "reacher_reach"])
def test_encode_matches_rosbags_and_decode_inverts_it(task):
    mod = _task(task)
    sm = SensorMessages(mod.SENSORS, mod.SENSOR_MESSAGES)
    assert sm.names == list(mod.SENSOR_MESSAGES)
    rng = np.random.default_rng(0)
    for _ in range(3):
        r = _readings(mod.SENSORS, rng)
        if "time" in r:
            r["time"] = np.float32((STAMP - START) / 1e9)  # the clock: the stamp's
        encoded = sm.encode(r, STAMP, START)
        assert [n for n, _, _ in encoded] == sm.names
        for name, ros_type, data in encoded:
            assert ros_type == sm.types[name] == mod.SENSOR_MESSAGES[name][0]
            fields = mod.SENSOR_MESSAGES[name][1]
            ref = _reference(ros_type, fields, r, mod.SENSORS, STAMP)
            want = bytes(TS.serialize_cdr(ref, full_type(ros_type)))
            assert data == want, (task, name)
            back = TS.deserialize_cdr(data, full_type(ros_type))
            assert back.header.stamp.sec * 10**9 + back.header.stamp.nanosec == STAMP
            values, stamp = sm.decode(name, want, START)
            assert stamp == STAMP and set(values) == set(fields.values()), name
            for key, s in fields.items():
                _close(values[s], r[s], key)
            if ros_type == "sensor_msgs/JointState":
                np.testing.assert_array_equal(back.position, r[fields["position"]])


def test_rosbags_reads_our_values():
    mod = _task("go1_push")
    sm = SensorMessages(mod.SENSORS, mod.SENSOR_MESSAGES)
    r = _readings(mod.SENSORS, np.random.default_rng(1))
    msgs = {n: TS.deserialize_cdr(d, full_type(t)) for n, t, d in sm.encode(r, STAMP)}
    js, imu, odom = msgs["joint_states"], msgs["imu"], msgs["odom"]
    assert js.name == [f"j{i}" for i in range(12)]
    np.testing.assert_array_equal(js.effort, r["joint_torque"])
    np.testing.assert_array_equal(imu.angular_velocity_covariance[[0, 4, 8]],
                                  mod.SENSORS["gyro"].noise ** 2)
    np.testing.assert_allclose([imu.linear_acceleration.x, imu.linear_acceleration.y,
                                imu.linear_acceleration.z], -9.81 * r["gravity"])
    assert imu.orientation_covariance[0] == -1 and imu.orientation.w == 1
    q = odom.pose.pose.orientation
    assert abs(2 * math.atan2(q.z, q.w) - float(r["heading"])) < 1e-9
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.pose.pose.position.z == 0 and odom.twist.twist.linear.x == float(r["body_vel"][0])


def test_bad_bytes_raise_value_error():
    mod = _task("panda_track")
    sm = SensorMessages(mod.SENSORS, mod.SENSOR_MESSAGES)
    r = _readings(mod.SENSORS, np.random.default_rng(2))
    data = dict((n, d) for n, _, d in sm.encode(r, STAMP))
    for name, d in data.items():
        for cut in (0, 3, 4, 10, 20, len(d) // 2, len(d) - 1):
            with pytest.raises(ValueError, match=name):
                sm.decode(name, d[:cut])
    six = T["sensor_msgs/msg/JointState"](
        header=_header(STAMP, ""), name=[f"j{i}" for i in range(6)], position=np.zeros(6),
        velocity=np.zeros(6), effort=np.zeros(0))
    with pytest.raises(ValueError, match="position has 6 values.*joint_pos.*7"):
        sm.decode("joint_states", bytes(TS.serialize_cdr(six, "sensor_msgs/msg/JointState")))
    rng = np.random.default_rng(3)
    for _ in range(200):
        junk = rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8).tobytes()
        for prefix in (b"", b"\x00\x01\x00\x00"):
            for name in data:
                try:
                    sm.decode(name, prefix + junk)
                except ValueError as e:
                    assert name in str(e)
    with pytest.raises(ValueError, match="not plain CDR"):
        sm.decode("target", b"\xff\xff\x00\x00" + data["target"][4:])
    with pytest.raises(ValueError, match="unknown message 'nope'"):
        sm.decode("nope", data["target"])


def test_bad_mappings_name_the_culprit():
    mod = _task("go1_push")
    with pytest.raises(ValueError, match="'imu'.*'angular_velocity'.*unknown sensor 'gyr0'"):
        SensorMessages(mod.SENSORS, {"imu": ("sensor_msgs/Imu", {"angular_velocity": "gyr0"})})
    with pytest.raises(ValueError, match="'imu'.*field 'orientation': unknown field key"):
        SensorMessages(mod.SENSORS, {"imu": ("sensor_msgs/Imu", {"orientation": "gyro"})})
    with pytest.raises(ValueError, match="'cam'.*unknown type 'sensor_msgs/Image'"):
        SensorMessages(mod.SENSORS, {"cam": ("sensor_msgs/Image", {"data": "gyro"})})
    with pytest.raises(ValueError, match="'odom'.*'yaw'.*'odom_xy'.*shape"):
        SensorMessages(mod.SENSORS, {"odom": ("nav_msgs/Odometry", {"yaw": "odom_xy"})})
    with pytest.raises(ValueError, match="'js'.*differ in size"):
        SensorMessages(mod.SENSORS, {"js": ("sensor_msgs/JointState",
                                            {"position": "joint_pos", "velocity": "gyro"})})


def test_node_supplied():
    got = {t: SensorMessages(_task(t).SENSORS, _task(t).SENSOR_MESSAGES).node_supplied
           for t in ("go1_push", "reacher_reach", "panda_track")}
    assert got == {"go1_push": ["last_act"], "reacher_reach": ["last_act"], "panda_track": []}


def test_clock_rides_on_the_stamp():
    """The clock is no value on the wire: every message of a step has the step's stamp,
    and decoding gives (stamp - start) / 1e9 (so a step's messages assemble by stamp)."""
    mod = _task("panda_track")
    sm = SensorMessages(mod.SENSORS, mod.SENSOR_MESSAGES, joint_names={
        "gripper_states": ["finger_left", "finger_right"]})
    r = _readings(mod.SENSORS, np.random.default_rng(4))
    for t in (0.0, 0.01, 1.234567, 12.5):
        r["time"] = np.float32(99.0)  # ignored: the stamp carries the clock
        stamp_ns = START + round(t * 1e9)
        out = dict((n, d) for n, _, d in sm.encode(r, stamp_ns, START))
        for name, data in out.items():
            values, got = sm.decode(name, data, START)
            assert got == stamp_ns, name
        values, _ = sm.decode("target", out["target"], START)
        assert values["time"].shape == () and abs(values["time"] - t) < 1e-9
        fingers = TS.deserialize_cdr(out["gripper_states"], "sensor_msgs/msg/JointState")
        assert fingers.name == ["finger_left", "finger_right"]
