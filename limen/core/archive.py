"""MAP-Elites archive over (observation dimension, reward AST node count).

Bin edges are fixed so a cell means the same thing at every iteration and across
runs (running min-max bins drift and make resumed runs disagree):

    observation dimension:  1-15 | 16-31 | 32-63 | 64-127 | 128-255 | 256-512
    reward AST nodes:       0-39 | 40-79 | 80-159 | 160-319 | 320-639 | 640+

Each cell keeps its best candidate (strictly higher fitness replaces it).
"""

from __future__ import annotations

import bisect
import math
import random
from typing import Iterable

OBS_DIM_EDGES = (16, 32, 64, 128, 256)
REWARD_NODE_EDGES = (40, 80, 160, 320, 640)


def _bin(value: int, edges: Iterable[int]) -> int:
    return bisect.bisect_right(list(edges), value)


class Archive:
    def __init__(self, obs_edges=OBS_DIM_EDGES, reward_edges=REWARD_NODE_EDGES):
        self.obs_edges = tuple(obs_edges)
        self.reward_edges = tuple(reward_edges)
        self.cells: dict[tuple[int, int], dict] = {}

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.obs_edges) + 1, len(self.reward_edges) + 1

    def cell(self, obs_dim: int, reward_nodes: int) -> tuple[int, int]:
        return _bin(obs_dim, self.obs_edges), _bin(reward_nodes, self.reward_edges)

    def add(self, elite: dict) -> str:
        """Offer a scored candidate (needs ``fitness``, ``obs_dim``, ``reward_nodes``).

        Returns ``"new"`` (empty cell filled), ``"improved"`` or ``"kept"``.
        """
        key = self.cell(elite["obs_dim"], elite["reward_nodes"])
        old = self.cells.get(key)
        if old is None:
            self.cells[key] = elite
            return "new"
        if elite["fitness"] > old["fitness"]:
            self.cells[key] = elite
            return "improved"
        return "kept"

    def improves(self, elite: dict) -> bool:
        """Would ``add`` fill or improve a cell with it (not keep the old elite)?"""
        old = self.cells.get(self.cell(elite["obs_dim"], elite["reward_nodes"]))
        return old is None or elite["fitness"] > old["fitness"]

    def elites(self) -> list[dict]:
        return list(self.cells.values())

    def top(self, k: int) -> list[dict]:
        return sorted(self.elites(), key=lambda e: -e["fitness"])[:k]

    def best_fitness(self) -> float | None:
        return max((e["fitness"] for e in self.elites()), default=None)

    def sample(self, rng: random.Random) -> dict:
        """A parent: the better of two elites drawn uniformly (binary tournament), among
        those that succeeded at all while any has: a 0.000 elite (stopped at the cascade)
        says nothing about which way to go, and a draw of it twice would waste a candidate."""
        elites = sorted(self.elites(), key=lambda e: e["id"])
        if not elites:
            raise ValueError("the archive is empty")
        elites = [e for e in elites if e["fitness"] > 0] or elites
        a, b = rng.choice(elites), rng.choice(elites)
        return a if a["fitness"] >= b["fitness"] else b

    def diverse(self, rng: random.Random, n: int, exclude: Iterable = ()) -> list[dict]:
        """Up to ``n`` elites from cells other than those of ``exclude`` (by id)."""
        skip = set(exclude)
        pool = [e for e in sorted(self.elites(), key=lambda e: e["id"]) if e["id"] not in skip]
        return rng.sample(pool, min(n, len(pool)))

    def stats(self) -> dict:
        fits = [e["fitness"] for e in self.elites()]
        total = math.prod(self.shape)
        return {
            "elites": len(fits),
            "cells": total,
            "coverage": len(fits) / total,
            "best": self.best_fitness(),
            "mean": sum(fits) / len(fits) if fits else None,
            "qd_score": sum(fits),
        }
