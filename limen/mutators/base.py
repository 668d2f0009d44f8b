"""The mutator interface: a parent and its context in, a new interface out."""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from limen.core.interface import Interface
from limen.core.task import Task


@dataclass
class MutationContext:
    task: Task
    parent: dict  # a candidate record: id, interface, fitness, per_seed, curves, ...
    top: list = field(default_factory=list)  # best records in the archive
    diverse: list = field(default_factory=list)  # records from other archive cells
    failures: list = field(default_factory=list)  # recent failed records (stage, error, trace)
    rng: random.Random = field(default_factory=random.Random)
    iteration: int = 0
    evolve: str = "joint"  # joint | reward | obs: which program the run changes
    iid: bool = False  # independent samples of one prompt, no feedback


class Proposal(NamedTuple):
    interface: Interface
    note: str  # one line saying what changed, for logs and reports
    meta: dict = {}  # mutator-specific details stored with the candidate


class Mutator(Protocol):
    name: str

    def propose(self, ctx: MutationContext) -> Proposal: ...


def record_interface(record: dict) -> Interface:
    return Interface(record["observation"], record["reward"])


class MutationError(RuntimeError):
    """A mutation that produced no candidate. ``meta`` (the prompt and reply, tokens,
    cost) is stored with the failed record; ``fatal`` stops the run."""

    def __init__(self, message: str, meta: dict | None = None, fatal: bool = False):
        super().__init__(message)
        self.meta = meta or {}
        self.fatal = fatal
