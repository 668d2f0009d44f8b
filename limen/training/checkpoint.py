"""A candidate's training saved after every chunk, so a stopped run takes it up where it was.

What is kept is the learner of every seed: the network parameters, the optimiser state
(its step count drives the learning-rate schedule), the observation statistics and the
random key, with the curve so far. The environments are not kept (on a MuJoCo task they
are a hundred MB or more per candidate): a training taken up again starts every
environment on a fresh episode, as the first chunk did. It is the same learner going on,
not a bit-identical replay of an unstopped run, and the result says so (``resumed``).

A checkpoint is one directory: ``learner-<chunk>.npz`` (the arrays) and ``meta.json``
(chunks done, the curve, seconds trained, and a fingerprint of everything that decides
the training). ``meta.json`` is written after its npz and names it, so a stop mid-write
leaves the previous checkpoint whole. One whose fingerprint differs is not used.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

LEARNER = ("params", "opt_state", "obs_stats", "key")  # the Runner fields a checkpoint keeps


class Saved(NamedTuple):
    chunk: int  # chunks done
    curves: list  # one metrics dict per chunk done
    run_s: float  # seconds of training so far
    arrays: list  # the learner's leaves, in tree order


def fingerprint(*parts) -> str:
    """A digest of what decides a training (JSON-ready parts: code, budget, config, seed)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _learner(runner):
    return tuple(getattr(runner, f) for f in LEARNER)


def host_array(x):
    """``x`` on the host as NumPy (a typed PRNG key as its key data)."""
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    return np.asarray(x)


def save(directory, tag: str, runner, chunk: int, curves: list, run_s: float) -> None:
    """Keep ``runner``'s learner after ``chunk`` chunks (replacing the one before)."""
    from limen.core.store import atomic_write

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    leaves = [host_array(x) for x in jax.tree.leaves(_learner(runner))]
    name = f"learner-{chunk:04d}.npz"
    with open(d / f".{name}.tmp", "wb") as f:
        np.savez(f, *leaves)
        f.flush()
        os.fsync(f.fileno())  # on disk before the meta.json that names it
    os.replace(d / f".{name}.tmp", d / name)
    meta = {"fingerprint": tag, "chunk": chunk, "npz": name, "run_s": run_s,
            "curves": curves}
    atomic_write(d / "meta.json", json.dumps(meta))
    for old in d.glob("learner-*.npz"):
        if old.name != name:
            old.unlink(missing_ok=True)


def load(directory, tag: str) -> tuple[Saved | None, str | None]:
    """The checkpoint in ``directory`` for a training fingerprinted ``tag``: ``(saved,
    None)``, or ``(None, why not)`` (``(None, None)`` where there is none)."""
    d = Path(directory)
    if not (d / "meta.json").exists():
        return None, None
    try:
        meta = json.loads((d / "meta.json").read_text())
        if meta.get("fingerprint") != tag:
            return None, "its training differs (code, budget, trainer or seed)"
        with np.load(d / meta["npz"]) as z:
            arrays = [z[f"arr_{i}"] for i in range(len(z.files))]
        return Saved(int(meta["chunk"]), list(meta["curves"]), float(meta["run_s"]),
                     arrays), None
    except (OSError, ValueError, KeyError, TypeError) as e:
        return None, f"unreadable ({type(e).__name__}: {e})"


def restore(runner, arrays: list):
    """``runner`` (fresh from ``init``: new episodes) with the saved learner in place.
    Raises ValueError where the arrays do not fit its structure."""
    learner = _learner(runner)
    leaves, tree = jax.tree.flatten(learner)
    if len(arrays) != len(leaves):
        raise ValueError(f"{len(arrays)} saved arrays for {len(leaves)} learner leaves")
    restored = []
    for now, saved in zip(leaves, arrays):
        typed = jax.dtypes.issubdtype(now.dtype, jax.dtypes.prng_key)
        like = jax.random.key_data(now) if typed else now
        if tuple(like.shape) != saved.shape or like.dtype != saved.dtype:
            raise ValueError(f"saved {saved.dtype}{list(saved.shape)} where the learner "
                             f"has {like.dtype}{list(like.shape)}")
        x = jax.device_put(saved, like.sharding)
        restored.append(jax.random.wrap_key_data(x, impl=jax.random.key_impl(now))
                        if typed else x)
    return runner._replace(**dict(zip(LEARNER, jax.tree.unflatten(tree, restored))))
