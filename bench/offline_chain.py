"""Interfaces like the ones evolution finds, for benches: offline mutations in a row."""

import random


def offline_chain(task, n: int) -> list:
    """The interfaces of ``n`` offline mutations, each of the one before (seeds 0..n-1)."""
    from limen.mutators import MutationContext, make_mutator

    parent, mut, out = {"id": "c0", "meta": {}, "fitness": 0.0}, make_mutator("offline"), []
    for i in range(n):
        p = mut.propose(MutationContext(task, parent, rng=random.Random(i)))
        parent = {"id": f"c{i}", "meta": p.meta, "fitness": 0.0}
        out.append(p.interface)
    return out
