"""One step's whole raw state as one message, for robots that can pack it: a Go1 step is
15 messages field by field, and on a small CPU the per-message cost of ROS, not φ,
limits the rate (results/README.md). ``/limen/<task>/raw_frame`` is a
``std_msgs/Float64MultiArray``: one layout dim per raw field in the task's order
(label = the field's name, size = stride = its number of values), then the step stamp's
dim (``limen.rosio.stamps``); data = the fields' values row-major, as float64 (integer fields
are exact up to 2^53). ``phi -p input:=frame`` reads it.
"""

from __future__ import annotations

import numpy as np

from limen.rosio import cdr
from limen.rosio.stamps import STAMP_PREFIX, stamp_label

TOPIC = "raw_frame"


def encode(layout, raw: dict, stamp_ns: int) -> bytes:
    """A raw dict (field -> array) as the frame message's CDR bytes."""
    b = cdr.Builder().u32(len(layout.slots) + 1)
    for name, (_, a, e, _) in layout.slots.items():
        b.string(name).u32(e - a).u32(e - a)
    b.string(stamp_label(stamp_ns)).u32(1).u32(1).u32(0)  # ... data_offset 0
    data = np.concatenate([np.asarray(raw[k], "<f8").reshape(-1) for k in layout.slots])
    return b.sequence(data).bytes()


class FrameReader:
    """Reads frame messages into a layout's buffers. The bytes before the data are
    the same for every message of a task but the stamp's digits, so they are checked by
    comparison with the expected ones, not parsed."""

    def __init__(self, layout):
        self.layout = layout
        zero = encode(layout, {k: np.zeros(e - a) for k, (_, a, e, _) in layout.slots.items()}, 0)
        self.size = sum(e - a for _, a, e, _ in layout.slots.values())
        self.head = len(zero) - 8 * self.size
        self.at = zero.rindex(STAMP_PREFIX.encode()) + len(STAMP_PREFIX)
        self.before, self.after = zero[:self.at], zero[self.at + 19:self.head]

    def read(self, b: bytes):
        """(buffers, stamp); ValueError if the message is not this task's frame."""
        if (len(b) != self.head + 8 * self.size or b[:self.at] != self.before
                or b[self.at + 19:self.head] != self.after):
            raise ValueError("not this task's raw frame (fields, sizes or order differ)")
        try:
            stamp = int(b[self.at:self.at + 19])
        except ValueError:
            raise ValueError("raw frame with a malformed stamp") from None
        data = np.frombuffer(b, "<f8", self.size, self.head)
        if not np.isfinite(data).all():
            bad = [k for k, (_, a, e, _) in self.layout.slots.items()
                   if not np.isfinite(data[self._flat(k)]).all()]
            raise ValueError(f"NaN or inf in {', '.join(bad)}")
        bufs = self.layout.new()
        o = 0
        for g, a, e, _ in self.layout.slots.values():
            bufs[g][a:e] = data[o:o + e - a]
            o += e - a
        return bufs, stamp

    def _flat(self, name):
        o = 0
        for k, (_, a, e, _) in self.layout.slots.items():
            if k == name:
                return slice(o, o + e - a)
            o += e - a
