"""A task's sensors as the standard ROS 2 messages a real robot's drivers publish them on.

In robot mode φ reads only the robot's sensors (``limen.core.sensors``). A task file
says which messages carry them (``SENSOR_MESSAGES``: message -> (ROS type, {field key:
sensor})), so that the robot-side node can subscribe to the driver's own topics instead of
topics of our making, and the simulator can publish exactly what that driver would.
:class:`SensorMessages` turns readings into those messages' CDR bytes and the bytes back
into readings, by hand: the node decodes at up to 1 kHz, and building message objects
(rclpy, rosbags) costs more than the rest of its step. Bytes are as ``rosbags`` writes
them (the tests hold them equal to its ``serialize_cdr``); see ``limen.rosio.cdr``.

Field keys (ours) per type:

- ``sensor_msgs/JointState``: ``position``, ``velocity``, ``effort``, each an (n,) sensor.
- ``sensor_msgs/Imu``: ``angular_velocity``, ``linear_acceleration`` (3,) and
  ``gravity``, a gravity *direction* (3,), sent as ``linear_acceleration = -9.81 *
  gravity`` (what an accelerometer at rest reads). The orientation is not provided
  (REP 145: ``orientation_covariance[0] = -1``), nor is a vector no sensor fills.
- ``nav_msgs/Odometry``: ``position_xy`` (2,), ``yaw`` () as a quaternion about z (decoded
  into (-pi, pi]), ``linear_velocity`` (3,) in the body frame (``child_frame_id``).
- ``geometry_msgs/PointStamped`` ``point``, ``geometry_msgs/Vector3Stamped`` ``vector``:
  (3,) or (2,) (z = 0 on the wire).
- any type: ``clock`` (), seconds since the episode's first stamp, carried by the header
  stamp: ``clock = (stamp_ns - start_ns) / 1e9``.

Covariance diagonals hold each sensor's white-noise variance, as a real driver reports
its own; unknown entries are 0. Sensors in no message are ``node_supplied``: the node
knows them itself (the action it sent).
"""

from __future__ import annotations

import math
import struct

import numpy as np

from limen.rosio.cdr import Builder
from limen.rosio.cdr_decode import _order, _seq

G = 9.81  # m/s^2: the accelerometer reads -G x the gravity direction at rest
_I32U32 = struct.Struct("<iI")
_F64 = np.dtype("<f8")

# Types whose body after the header (and child_frame_id) is a fixed run of float64s:
# (count, {field: (first index, scale, covariance diagonal indices, allowed sizes)}).
# A sensor value v goes on the wire as scale * v; a covariance entry as (scale * noise)^2.
_FIXED = {
    "sensor_msgs/Imu": (37, {  # orientation 0-3, its cov 4-12, angular 13-15, cov 16-24,
        "angular_velocity": (13, 1.0, (16, 20, 24), (3,)),  # linear 25-27, cov 28-36
        "linear_acceleration": (25, 1.0, (28, 32, 36), (3,)),
        "gravity": (25, -G, (28, 32, 36), (3,)),
    }),
    "nav_msgs/Odometry": (85, {  # position 0-2, quaternion 3-6, pose cov 6x6 7-42,
        "position_xy": (0, 1.0, (7, 14), (2,)),  # twist 43-48, twist cov 6x6 49-84
        "yaw": (3, 1.0, (42,), ()),
        "linear_velocity": (43, 1.0, (49, 56, 63), (3,)),
    }),
    "geometry_msgs/PointStamped": (3, {"point": (0, 1.0, (), (2, 3))}),
    "geometry_msgs/Vector3Stamped": (3, {"vector": (0, 1.0, (), (2, 3))}),
}
_JOINT = "sensor_msgs/JointState"
_JOINT_FIELDS = ("position", "velocity", "effort")
FIELDS = {_JOINT: _JOINT_FIELDS + ("clock",),
          **{t: tuple(f) + ("clock",) for t, (_, f) in _FIXED.items()}}
FRAME_IDS = {_JOINT: "", "sensor_msgs/Imu": "imu_link", "nav_msgs/Odometry": "odom",
             "geometry_msgs/PointStamped": "world", "geometry_msgs/Vector3Stamped": "world"}
CHILD_FRAME_ID = "base_link"  # Odometry's twist is in the body frame


def full_type(ros_type: str) -> str:
    """``sensor_msgs/JointState`` -> ``sensor_msgs/msg/JointState`` (rosbags', rclpy's)."""
    pkg, name = ros_type.split("/")
    return f"{pkg}/msg/{name}"


class _Message:
    """One message's layout: its type, fields, frames and (for a fixed body) template."""

    def __init__(self, name, ros_type, fields, sensors, joint_names, frame_id):
        self.name, self.type, self.fields = name, ros_type, dict(fields)
        self.clock = self.fields.pop("clock", None)
        self.frame_id = FRAME_IDS[ros_type] if frame_id is None else frame_id
        where = f"message {name!r} ({ros_type})"
        if ros_type == _JOINT:
            sizes = {int(np.prod(sensors[s].shape)) for s in self.fields.values()}
            if len(sizes) > 1:  # the arrays run parallel to one name list
                raise ValueError(f"{where}: joint sensors differ in size ({sorted(sizes)})")
            self.n = sizes.pop() if sizes else 0
            self.joint_names = (list(joint_names) if joint_names is not None
                                else [f"j{i}" for i in range(self.n)])
            if len(self.joint_names) != self.n:
                raise ValueError(f"{where}: {len(self.joint_names)} joint names for "
                                 f"{self.n} joints")
            return
        count, spec = _FIXED[ros_type]
        if "gravity" in self.fields and "linear_acceleration" in self.fields:
            raise ValueError(f"{where}: gravity and linear_acceleration share the "
                             "accelerometer; map one")
        self.count = count
        self.template = t = np.zeros(count)
        if ros_type == "sensor_msgs/Imu":  # orientation (identity) not provided, nor unfilled
            # vectors (REP 145)
            t[3], t[4] = 1.0, -1.0
            for key, first in (("angular_velocity", 16), ("linear_acceleration", 28)):
                if key not in self.fields and not (key == "linear_acceleration"
                                                   and "gravity" in self.fields):
                    t[first] = -1.0
        elif ros_type == "nav_msgs/Odometry":
            t[6] = 1.0  # identity quaternion (x, y, z, w)
        for key, s in self.fields.items():
            _, scale, cov, _ = spec[key]
            t[list(cov)] = (scale * getattr(sensors[s], "noise", 0.0)) ** 2


class SensorMessages:
    """A task's ``SENSOR_MESSAGES`` over its ``SENSORS``: readings <-> CDR bytes.

    ``joint_names``: {JointState message: names} (default ``j0, j1, ...``);
    ``frame_ids``: {message: header frame_id} over the defaults (``FRAME_IDS``).
    """

    def __init__(self, sensors: dict, messages: dict, joint_names: dict | None = None,
                 frame_ids: dict | None = None):
        self.sensors = sensors
        self.shapes = {n: tuple(s.shape) for n, s in sensors.items()}
        joint_names, frame_ids = joint_names or {}, frame_ids or {}
        self._messages = {}
        for name, entry in messages.items():
            try:
                ros_type, fields = entry
            except (TypeError, ValueError):
                raise ValueError(f"message {name!r}: expected (ROS type, {{field: sensor}}), "
                                 f"got {entry!r}") from None
            ros_type = ros_type.replace("/msg/", "/")
            if ros_type not in FIELDS:
                raise ValueError(f"message {name!r}: unknown type {ros_type!r} "
                                 f"(known: {', '.join(FIELDS)})")
            for key, s in fields.items():
                self._check_field(name, ros_type, key, s)
            self._messages[name] = _Message(name, ros_type, fields, sensors,
                                            joint_names.get(name), frame_ids.get(name))
        unknown = set(joint_names) - {n for n, m in self._messages.items() if m.type == _JOINT}
        if unknown:
            raise ValueError(f"joint_names for {sorted(unknown)}: no such JointState message")

    def _check_field(self, name, ros_type, key, sensor):
        where = f"message {name!r} ({ros_type}) field {key!r}"
        if key not in FIELDS[ros_type]:
            raise ValueError(f"{where}: unknown field key (known: "
                             f"{', '.join(FIELDS[ros_type])})")
        if sensor not in self.shapes:
            raise ValueError(f"{where}: unknown sensor {sensor!r} (sensors: "
                             f"{', '.join(self.shapes)})")
        shape = self.shapes[sensor]
        if key == "clock":
            ok, want = shape == (), "()"
        elif ros_type == _JOINT:
            ok, want = len(shape) == 1, "(n,)"
        else:
            sizes = _FIXED[ros_type][1][key][3]
            ok = shape == sizes if sizes == () else len(shape) == 1 and shape[0] in sizes
            want = " or ".join(f"({n},)" for n in sizes) or "()"
        if not ok:
            raise ValueError(f"{where}: sensor {sensor!r} has shape {shape}, needs {want}")

    @property
    def names(self) -> list:
        return list(self._messages)

    @property
    def types(self) -> dict:
        return {n: m.type for n, m in self._messages.items()}

    def sensors_in(self, name: str) -> list:
        """The sensors message ``name`` carries."""
        m = self._messages[name]
        return list(dict.fromkeys(list(m.fields.values()) + ([m.clock] if m.clock else [])))

    @property
    def node_supplied(self) -> list:
        """Sensors in no message, in ``SENSORS`` order: the robot-side node supplies them."""
        carried = {s for n in self._messages for s in self.sensors_in(n)}
        return [s for s in self.shapes if s not in carried]

    # -- encoding -------------------------------------------------------------------------

    def encode(self, readings: dict, stamp_ns: int, start_ns: int = 0) -> list:
        """[(message name, ROS type, CDR bytes)] for every message, all stamped
        ``stamp_ns``: a ``clock`` reading is not written, it *is* the stamp (one step's
        messages share a stamp, so the robot-side node can assemble them by it)."""
        return [(n, m.type, self._encode(m, readings, stamp_ns, start_ns))
                for n, m in self._messages.items()]

    def _value(self, readings, sensor):
        try:
            v = np.asarray(readings[sensor], np.float64)
        except KeyError:
            raise ValueError(f"no reading for sensor {sensor!r}") from None
        if v.size != max(1, int(np.prod(self.shapes[sensor]))):
            raise ValueError(f"sensor {sensor!r}: reading of shape {v.shape}, "
                             f"expected {self.shapes[sensor]}")
        return v.reshape(-1)

    def _encode(self, m, readings, stamp_ns, start_ns):
        b = Builder().raw(_I32U32.pack(stamp_ns // 10**9, stamp_ns % 10**9), 4)
        b.string(m.frame_id)
        if m.type == _JOINT:
            b.u32(m.n)
            for name in m.joint_names:
                b.string(name)
            for key in _JOINT_FIELDS:
                s = m.fields.get(key)
                b.sequence(self._value(readings, s) if s else np.zeros(0, _F64))
            return b.bytes()
        if m.type == "nav_msgs/Odometry":
            b.string(CHILD_FRAME_ID)
        body = m.template.copy()
        spec = _FIXED[m.type][1]
        for key, s in m.fields.items():
            v, (first, scale, _, _) = self._value(readings, s), spec[key]
            if key == "yaw":
                body[first + 2:first + 4] = math.sin(v[0] / 2), math.cos(v[0] / 2)
            else:
                body[first:first + v.size] = scale * v
        return b.raw(body.astype(_F64).tobytes(), 8).bytes()

    # -- decoding -------------------------------------------------------------------------

    def decode(self, name: str, data: bytes, start_ns: int = 0) -> tuple:
        """({sensor: float64 array of its shape}, header stamp in ns) from message
        ``name``'s CDR bytes (little- or big-endian). :class:`ValueError` if they do not
        parse or do not fit the sensors."""
        try:
            m = self._messages[name]
        except KeyError:
            raise ValueError(f"unknown message {name!r} (messages: "
                             f"{', '.join(self._messages)})") from None
        try:
            out, stamp = self._decode(m, data)
        except struct.error as e:
            raise ValueError(f"message {name!r} ({m.type}): truncated: {e}") from None
        except ValueError as e:
            raise ValueError(f"message {name!r} ({m.type}): {e}") from None
        if m.clock is not None:
            out[m.clock] = np.array((stamp - start_ns) / 1e9)
        return out, stamp

    def _decode(self, m, b):
        end = _order(b)
        sec, nsec = struct.unpack_from(end + "iI", b, 4)
        o = _skip_string(b, 12, end)
        if m.type == _JOINT:
            o += -(o - 4) % 4
            (names,) = struct.unpack_from(end + "I", b, o)
            o += 4
            for _ in range(names):
                o = _skip_string(b, o, end)
            out = {}
            for key in _JOINT_FIELDS:
                a, o = _seq(b, o, end, "d", 8)
                s = m.fields.get(key)
                if s is not None:
                    if a.size != m.n:
                        raise ValueError(f"{key} has {a.size} values, sensor {s!r} "
                                         f"needs {m.n}")
                    out[s] = a.astype(np.float64)
            return out, sec * 10**9 + nsec
        if m.type == "nav_msgs/Odometry":
            o = _skip_string(b, o, end)
        o += -(o - 4) % 8
        if o + 8 * m.count > len(b):
            raise ValueError(f"truncated: {len(b)} bytes, the body needs {o + 8 * m.count}")
        body = np.frombuffer(b, np.dtype(end + "f8"), m.count, o)
        spec, out = _FIXED[m.type][1], {}
        for key, s in m.fields.items():
            first, scale, _, _ = spec[key]
            if key == "yaw":
                x, y, z, w = body[first:first + 4]
                out[s] = np.array(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
            else:
                n = self.shapes[s][0]
                out[s] = body[first:first + n] / scale  # a float64 copy, native order
        return out, sec * 10**9 + nsec


def _skip_string(b, o: int, end: str) -> int:
    """The offset after the CDR string at ``o`` (aligned there first)."""
    o += -(o - 4) % 4
    (n,) = struct.unpack_from(end + "I", b, o)
    if n == 0 or o + 4 + n > len(b) or b[o + 3 + n] != 0:
        raise ValueError(f"garbled string at byte {o} (length {n}, message {len(b)} bytes)")
    return o + 4 + n
