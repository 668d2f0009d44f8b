"""The offline mutator writes real, valid, varied programs from the task's hints."""

import random

import pytest

from limen.evaluate import check
from limen.mutators import MutationContext, make_mutator
from limen.mutators import xland_genes


def chain(task, n, seed=0):
    m, parent, out = make_mutator("offline"), {"id": "c0", "meta": {}, "fitness": 0.0}, []
    for i in range(n):
        p = m.propose(MutationContext(task, parent, rng=random.Random(f"{seed}:{i}")))
        out.append(p)
        parent = {"id": f"c{i + 1}", "meta": p.meta, "fitness": 0.0}
    return out


@pytest.mark.parametrize("name", ["easy", "medium", "hard"])
def test_mutants_pass_every_check(name, request):
    task = request.getfixturevalue(name)
    proposals = chain(task, 5)
    dims = set()
    for p in proposals:
        c = check(task, p.interface)
        dims.add(c.obs_dim)
        assert p.note and p.meta["genome"]["obs"] and p.meta["genome"]["reward"]
    assert len(dims) > 1, "mutations should change the observation"


def test_every_feature_and_term_renders_and_checks(medium, easy):
    for task in (medium, easy):
        hints = task.offline
        genome = {"obs": xland_genes.feature_names(hints),
                  "reward": xland_genes.reward_terms(hints)}
        # All views at once exceed 512 values; check them in two halves.
        views = [f for f in genome["obs"] if f.startswith(("view", "seen"))]
        rest = [f for f in genome["obs"] if f not in views]
        for obs in (rest + views[:3], rest + views[3:]):
            src = xland_genes.render({"obs": obs, "reward": genome["reward"]}, hints)
            from limen.program import Interface
            c = check(task, Interface.from_text(src))
            assert c.obs_dim > 30


def test_same_seed_same_child(medium):
    a = [p.interface.observation for p in chain(medium, 3, seed=7)]
    b = [p.interface.observation for p in chain(medium, 3, seed=7)]
    c = [p.interface.observation for p in chain(medium, 3, seed=8)]
    assert a == b and a != c


def test_foreign_parent_starts_from_the_default_genome(medium):
    m = make_mutator("offline")
    p = m.propose(MutationContext(medium, {"id": "llm", "meta": {}, "fitness": 0.5},
                                  rng=random.Random(0)))
    g = p.meta["genome"]
    assert g != xland_genes.default_genome()
    assert ("view7" in g["obs"]) or any(op.startswith(("-obs view7", "obs view7")) for op in p.meta["ops"])


def test_crossover_takes_from_top_performers(medium):
    m = make_mutator("offline")
    mate = {"id": "c9", "fitness": 0.9,
            "meta": {"genome": {"obs": ["rel_pick", "rel_target", "phase"],
                                "reward": {"approach": 0.2, "pickup": 1.0}}}}
    parent = {"id": "c1", "fitness": 0.1, "meta": {"genome": xland_genes.default_genome()}}
    got = set()
    for s in range(40):
        p = m.propose(MutationContext(medium, parent, top=[mate], rng=random.Random(s)))
        if any(op.startswith("crossover") for op in p.meta["ops"]):
            got |= set(p.meta["genome"]["obs"]) & {"rel_pick", "rel_target", "phase"}
    assert got
