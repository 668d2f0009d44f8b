"""Mutators propose new interfaces from a parent. ``make_mutator`` picks one by name."""

from limen.mutators.base import MutationContext, Mutator, Proposal


def make_mutator(name: str, **options) -> Mutator:
    if name == "offline":
        from limen.mutators.offline import OfflineMutator
        return OfflineMutator(**options)
    raise ValueError(f"unknown mutator {name!r}; available: offline")


__all__ = ["MutationContext", "Mutator", "Proposal", "make_mutator"]
