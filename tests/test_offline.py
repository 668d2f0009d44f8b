"""The offline mutator writes real, valid, varied programs from the task's hints."""

import random

import pytest

from limen.training.evaluate import check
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
            from limen.safety.program import Interface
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


def test_no_proposal_undoes_its_own_edit(medium):
    # seen on panda-track: "+reward action_rate; -reward action_rate; +obs ctrl_error"
    m = make_mutator("offline")
    parent = {"id": "c1", "fitness": 0.1, "meta": {"genome": xland_genes.default_genome()}}
    compound = 0
    for s in range(300):
        ops = m.propose(MutationContext(medium, parent, rng=random.Random(s))).meta["ops"]
        compound += len(ops) > 1
        for kind in ("obs", "reward"):
            added = {op.split()[1] for op in ops if op.startswith(f"+{kind} ")}
            removed = {op.split()[1] for op in ops if op.startswith(f"-{kind} ")}
            assert not added & removed, ops
    assert compound > 100  # most proposals chain edits: the rule was put to the test


def _bfs(grid, goal, passable):
    """Steps from every cell to the nearest goal cell, by breadth-first search."""
    import collections

    import numpy as np

    far = 4 * max(grid.shape[:2])
    dist = np.where(goal, 0.0, far)
    todo = collections.deque(zip(*np.nonzero(goal)))
    while todo:
        y, x = todo.popleft()
        for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            v, u = y + dy, x + dx
            if 0 <= v < grid.shape[0] and 0 <= u < grid.shape[1] and passable[v, u] \
                    and dist[v, u] > dist[y, x] + 1:
                dist[v, u] = dist[y, x] + 1
                todo.append((v, u))
    return dist


def test_walking_distance_goes_round_walls_and_through_doors(hard):
    """The path genes' distance is the true shortest walk in the four-rooms grid (doors
    included), to the pyramid while the pocket is empty and, once carrying, to a floor
    cell next to the hex (where the ball can be put down)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    src = xland_genes.render({"obs": ["path_ego", "path_dist"], "reward": {"path": 0.1}},
                             hard.offline)
    from limen.safety.program import load_function
    helper = load_function(src, "observation", "_walk", hard.constants)  # as a worker loads it
    ns = helper.__globals__  # the program's own constants: PICK, CARRY, TARGET, ...
    walk = jax.jit(helper)
    h, w = hard.constants["H"], hard.constants["W"]
    every = jnp.stack(jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij"), -1).reshape(-1, 2)
    carry = jnp.array(ns["CARRY"], jnp.uint8)
    detours = 0
    for seed in range(6):
        state = hard.reset(jax.random.key(seed))
        grid = np.asarray(state.grid)
        passable = np.isin(grid[..., 0], [ns["FLOOR"], ns["DOOR_CLOSED"], ns["DOOR_OPEN"]])
        for holding, obj in ((False, ns["PICK"]), (True, ns["TARGET"])):
            s = state.replace(agent=state.agent.replace(pocket=carry)) if holding else state
            goal = (grid[..., 0] == obj[0]) & (grid[..., 1] == obj[1])
            if holding:  # where the ball can go down: floor next to the hex
                around = np.zeros_like(goal)
                for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    around |= np.roll(goal, (dy, dx), (0, 1))
                goal = around & (grid[..., 0] == ns["FLOOR"])
            want = _bfs(grid, goal, passable)
            got = np.asarray(walk(s, every)).reshape(h, w)
            assert np.array_equal(got[passable], want[passable]), (seed, holding)
            y, x = np.asarray(state.agent.position)
            manhattan = np.abs(np.argwhere(want == 0) - [y, x]).sum(1).min()
            detours += want[y, x] > manhattan
    assert detours > 0, "some layout should need a walk longer than the straight line"
