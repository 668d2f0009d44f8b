"""CDR bytes for the few ROS 2 message types LIMEN's bags and streams carry, without
building message objects: a bag of thousands of steps is written several times faster.

Little-endian CDR as ``rosbags`` writes it (tests hold the bytes equal to its
``serialize_cdr`` and decode them with the official ``mcap_ros2`` reader): a 4-byte
encapsulation header, then each primitive aligned to its size counted from after that
header, strings as uint32 length (with the NUL) + bytes + NUL, sequences as uint32
count + elements (aligned only when there is one), no trailing padding.
"""

from __future__ import annotations

import struct
from functools import lru_cache

import numpy as np

from limen.rosio.stamps import STAMP_PREFIX, stamp_label

HEADER = b"\x00\x01\x00\x00"  # CDR, little-endian, no options
_U32, _I32U32, _F32 = struct.Struct("<I"), struct.Struct("<iI"), struct.Struct("<f")
_STAMP = STAMP_PREFIX.encode()


class Builder:
    """Appends fields in order, padding as CDR aligns them."""

    def __init__(self):
        self.parts, self.n = [HEADER], 0

    def _put(self, b: bytes, align: int) -> None:
        pad = -self.n % align
        if pad:
            self.parts.append(b"\x00" * pad)
        self.parts.append(b)
        self.n += pad + len(b)

    def u32(self, v: int) -> Builder:
        self._put(_U32.pack(v), 4)
        return self

    def string(self, s: str) -> Builder:
        b = s.encode() + b"\x00"
        self.u32(len(b))._put(b, 1)
        return self

    def sequence(self, a: np.ndarray) -> Builder:
        """A flat array already in the wire dtype (little-endian)."""
        self.u32(a.size)
        if a.size:
            self._put(a.tobytes(), a.itemsize)
        return self

    def raw(self, b: bytes, align: int) -> Builder:
        self._put(b, align)
        return self

    def bytes(self) -> bytes:
        return b"".join(self.parts)


@lru_cache(maxsize=1024)
def _multiarray_prefix(label: str, shape: tuple, itemsize: int, stamped: bool) -> bytes:
    """Everything of a ``*MultiArray`` before its data: the layout (one dim per axis,
    row-major strides; a scalar has none; ``stamped``: then a dim of size 1 labelled by a
    fixed-width stamp of zeros, patched per message), ``data_offset`` 0, the count and the
    padding. It depends only on these arguments, so a field's messages share it."""
    b = Builder().u32(len(shape) + stamped)
    strides = np.cumprod(shape[::-1])[::-1] if shape else ()
    for i, (n, s) in enumerate(zip(shape, strides)):
        b.string(label if len(shape) == 1 else f"{label}.{i}").u32(int(n)).u32(int(s))
    if stamped:
        b.string(stamp_label(0)).u32(1).u32(1)
    b.u32(0)  # data_offset
    size = int(np.prod(shape)) if shape else 1
    b.u32(size)
    if size:
        b.raw(b"", itemsize)  # the data's alignment
    return b.bytes()


def multiarray(label: str, a: np.ndarray, dtype, stamp_ns: int | None = None) -> bytes:
    """``std_msgs/*MultiArray`` of ``a`` cast to ``dtype`` (float64, float32 or int32);
    with ``stamp_ns`` the layout ends with the step stamp's dim (``limen.robot.phi``)."""
    a = np.asarray(a, np.dtype(dtype).newbyteorder("<"))  # tobytes() is row-major
    if stamp_ns is None:
        return _multiarray_prefix(label, a.shape, a.itemsize, False) + a.tobytes()
    prefix, at = _stamped_prefix(label, a.shape, a.itemsize)
    digits = stamp_label(stamp_ns)[len(STAMP_PREFIX):].encode()
    return prefix[:at] + digits + prefix[at + len(digits):] + a.tobytes()


@lru_cache(maxsize=1024)
def _stamped_prefix(label: str, shape: tuple, itemsize: int) -> tuple[bytes, int]:
    """The stamped prefix and where its stamp's digits start."""
    prefix = _multiarray_prefix(label, shape, itemsize, True)
    return prefix, prefix.rindex(_STAMP) + len(_STAMP)


def float32(v: float) -> bytes:
    """``std_msgs/msg/Float32``."""
    return HEADER + _F32.pack(v)


def joint_state(stamp_ns: int, names, position: np.ndarray, velocity: np.ndarray) -> bytes:
    """``sensor_msgs/msg/JointState`` with an empty ``frame_id`` and no effort."""
    f64 = np.dtype("<f8")
    b = Builder().raw(_I32U32.pack(stamp_ns // 10**9, stamp_ns % 10**9), 4).string("")
    b.u32(len(names))
    for name in names:
        b.string(name)
    b.sequence(np.asarray(position, f64).reshape(-1))
    b.sequence(np.asarray(velocity, f64).reshape(-1))
    return b.sequence(np.zeros(0, f64)).bytes()
