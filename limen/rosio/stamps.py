"""The step stamp on raw-state messages, so a robot-side frame never mixes two steps.

JointState carries it in ``header.stamp``; a ``*MultiArray`` as a last layout dim of
size 1 (stride 1) labelled ``stamp:<19 digits>``, the stamp in nanoseconds. The width is
fixed so an encoder can patch the digits into a cached prefix; readers of the field's
shape drop that dim. All messages of one step carry the same stamp.
"""

STAMP_PREFIX = "stamp:"


def stamp_label(stamp_ns: int) -> str:
    return f"{STAMP_PREFIX}{int(stamp_ns):019d}"


def stamp_of(labels) -> int | None:
    """The stamp in a layout's dim labels (the last one), or None if unstamped."""
    if labels and labels[-1].startswith(STAMP_PREFIX):
        try:
            return int(labels[-1][len(STAMP_PREFIX):])
        except ValueError:
            return None
    return None
