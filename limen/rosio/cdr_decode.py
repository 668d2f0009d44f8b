"""Reading the raw-state messages ``phi`` subscribes to straight from their CDR bytes.

rclpy turns every message into Python objects before a callback sees it (about 10-20
µs for a small ``Float64MultiArray`` on a loaded core); a Go1 frame is 15 messages at
up to 1 kHz. Subscribed with ``raw=True``, the node gets the bytes and these functions
return the values as a NumPy view and the step stamp, in a few microseconds.

Little-endian or big-endian CDR (the 4-byte encapsulation header says which); each
primitive aligned to its size counted from after that header. A message that does not
parse raises :class:`ValueError`.
"""

from __future__ import annotations

import struct

import numpy as np

from limen.rosio.stamps import STAMP_PREFIX

_PREFIX = STAMP_PREFIX.encode()
_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}  # CDR_BE, CDR_LE


def _order(b: bytes) -> str:
    try:
        return _ORDER[bytes(b[:2])]
    except KeyError:
        raise ValueError(f"not plain CDR (encapsulation {bytes(b[:4]).hex()})") from None


def _stamp(label: bytes) -> int | None:
    if label.startswith(_PREFIX):
        try:
            return int(label[len(_PREFIX):])
        except ValueError:
            return None
    return None


def _seq(b, o: int, end: str, dtype: str, size: int):
    """A sequence of fixed-size numbers at offset ``o``: (array view, offset after)."""
    o += -(o - 4) % 4
    (n,) = struct.unpack_from(end + "I", b, o)
    o += 4
    if n:
        o += -(o - 4) % size
    if o + n * size > len(b):
        raise ValueError("sequence runs past the message")
    return np.frombuffer(b, np.dtype(end + dtype), n, o), o + n * size


def multiarray(b, dtype: str) -> tuple[np.ndarray, int | None]:
    """``std_msgs/*MultiArray`` bytes -> (data, stamp of its last layout dim or None).
    ``dtype``: "d" (Float64), "f" (Float32) or "i" (Int32)."""
    end = _order(b)
    try:
        (ndim,) = struct.unpack_from(end + "I", b, 4)
        o, label = 8, b""
        for _ in range(ndim):
            o += -(o - 4) % 4
            (n,) = struct.unpack_from(end + "I", b, o)
            label = bytes(b[o + 4:o + 3 + n])  # without the NUL
            o += 4 + n
            o += -(o - 4) % 4 + 8  # size, stride
        o += 4  # data_offset
        data, _ = _seq(b, o, end, dtype, struct.calcsize(dtype))
    except struct.error as e:
        raise ValueError(f"truncated MultiArray: {e}") from None
    return data, _stamp(label)


def joint_state(b) -> tuple[np.ndarray, np.ndarray, int | None]:
    """``sensor_msgs/JointState`` bytes -> (position, velocity, header stamp in ns or None
    when it is zero)."""
    end = _order(b)
    try:
        sec, nsec, n = struct.unpack_from(end + "iII", b, 4)
        o = 16 + n  # frame_id
        o += -(o - 4) % 4
        (names,) = struct.unpack_from(end + "I", b, o)
        o += 4
        for _ in range(names):
            o += -(o - 4) % 4
            (n,) = struct.unpack_from(end + "I", b, o)
            o += 4 + n
        position, o = _seq(b, o, end, "d", 8)
        velocity, o = _seq(b, o, end, "d", 8)
    except struct.error as e:
        raise ValueError(f"truncated JointState: {e}") from None
    stamp = sec * 10**9 + nsec
    return position, velocity, stamp or None
