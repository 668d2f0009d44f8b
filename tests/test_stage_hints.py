"""Stage hints: a goal listed as stages gets per-stage genes; a goal without them gets
exactly the genes it got before stages existed."""

import dataclasses
import random

import jax
import jax.numpy as jnp
import pytest

from limen.mutators import MutationContext, make_mutator, xland_genes
from limen.safety.program import Interface, load_function
from limen.core.task import load_task
from limen.training.evaluate import check


@pytest.fixture(scope="module")
def chain_task():
    return load_task("gridworld-chain")


def _without_stages(task, stages=None):
    hints = {k: v for k, v in task.offline.items() if k != "stages"}
    if stages is not None:
        hints["stages"] = stages
    return dataclasses.replace(task, offline=hints)


def _proposals(task, n, seed=0, evolve="joint"):
    m, parent, out = make_mutator("offline"), {"id": "c0", "meta": {}, "fitness": 0.0}, []
    for i in range(n):
        p = m.propose(MutationContext(task, parent, rng=random.Random(f"{seed}:{i}"),
                                      evolve=evolve))
        out.append(p)
        parent = {"id": f"c{i + 1}", "meta": p.meta, "fitness": 0.0}
    return out


STAGE_FEATURES = ["stage", "stage_aim"] + [f"stage{k}_{kind}" for k in range(3)
                                           for kind in ("rel", "ego", "dist")]
STAGE_TERMS = ["stage0_progress", "stage1_progress", "stage2_progress", "stage_advance"]


def test_stages_add_per_stage_features_terms_and_an_indicator(chain_task):
    hints = chain_task.offline
    assert xland_genes.feature_names(hints)[-len(STAGE_FEATURES):] == STAGE_FEATURES
    assert list(xland_genes.reward_terms(hints))[-len(STAGE_TERMS):] == STAGE_TERMS
    genome = {"obs": STAGE_FEATURES, "reward": {t: 0.5 for t in STAGE_TERMS}}
    c = check(chain_task, Interface.from_text(xland_genes.render(genome, hints)))
    # one-hot of 3 stages, aim (3), and per stage: rel (3 per object), ego (2 per object), dist
    assert c.obs_dim == 3 + 3 + (3 + 2 + 1) + (6 + 4 + 1) + (3 + 2 + 1)


def _stage_genes(proposal):
    genome = proposal.meta["genome"]
    return {g for g in list(genome["obs"]) + list(genome["reward"]) if xland_genes.is_stage_gene(g)}


def test_chained_proposals_use_stage_genes_and_pass_the_checks(chain_task):
    # Chains from a few loop seeds (a gene is one of ~50: one chain may miss some kinds).
    proposals = [p for seed in range(9) for p in _proposals(chain_task, 20, seed=seed)]
    used = set().union(*(_stage_genes(p) for p in proposals))
    assert "stage" in used, "the stage indicator should be proposed"
    assert used & set(STAGE_TERMS) and used & set(STAGE_FEATURES[2:])
    # Each check compiles: one proposal with the indicator, one with a progress term.
    with_indicator = next(p for p in proposals if "stage" in _stage_genes(p))
    with_progress = next(p for p in proposals if _stage_genes(p) & set(STAGE_TERMS))
    for p in (with_indicator, with_progress):
        check(chain_task, p.interface)


def _stage_fn(task, name="_stage"):
    genome = {"obs": ["stage"], "reward": {"stage_advance": 0.5}}
    return jax.jit(load_function(xland_genes.render(genome, task.offline), "observation", name,
                                 task.constants))


def _cell(grid, obj):
    ys, xs = jnp.nonzero((grid[..., 0] == obj[0]) & (grid[..., 1] == obj[1]), size=1)
    return int(ys[0]), int(xs[0])


def test_stage_indicator_on_hand_built_states(chain_task):
    stage = _stage_fn(chain_task)
    c = chain_task.constants
    key, ball, star = (c["KEY"], c["YELLOW"]), (c["BALL"], c["BLUE"]), (c["STAR"], c["RED"])
    floor = jnp.array([c["FLOOR"], c["BLACK"]], jnp.uint8)
    s0 = chain_task.reset(jax.random.key(3))
    assert int(stage(s0)) == 0  # the key lies on the floor
    ky, kx = _cell(s0.grid, key)
    by, bx = _cell(s0.grid, ball)
    holding_key = s0.replace(grid=s0.grid.at[ky, kx].set(floor),
                             agent=s0.agent.replace(pocket=jnp.array(key, jnp.uint8)))
    assert int(stage(holding_key)) == 1
    made = s0.replace(grid=s0.grid.at[ky, kx].set(floor).at[by, bx].set(jnp.array(star, jnp.uint8)))
    assert int(stage(made)) == 2  # the key is used up and the star lies where the ball was
    holding_star = made.replace(grid=made.grid.at[by, bx].set(floor),
                                agent=made.agent.replace(pocket=jnp.array(star, jnp.uint8)))
    assert int(stage(holding_star)) == 3  # the goal
    # The one-hot indicator names the stage, the last one once the goal is held.
    obs = jax.jit(load_function(xland_genes.render({"obs": ["stage"], "reward": {}},
                                                   chain_task.offline), "observation",
                                "get_observation", c))
    assert [int(jnp.argmax(obs(s))) for s in (s0, holding_key, made, holding_star)] == [0, 1, 2, 2]


def test_stage_follows_the_real_dynamics(chain_task):
    """Putting the key down beside the ball with the task's own step makes the star and
    moves the indicator to the last stage; putting it down elsewhere goes back to the first."""
    stage = _stage_fn(chain_task)
    c = chain_task.constants
    key, ball = (c["KEY"], c["YELLOW"]), (c["BALL"], c["BLUE"])
    floor = jnp.array([c["FLOOR"], c["BLACK"]], jnp.uint8)
    s0 = chain_task.reset(jax.random.key(0))
    grid = jnp.where((s0.grid[..., :1] > c["WALL"]), floor, s0.grid)  # an empty room
    grid = grid.at[4, 5].set(jnp.array(ball, jnp.uint8))
    agent = s0.agent.replace(position=jnp.array([4, 3]), direction=jnp.array(1),  # facing (4, 4)
                             pocket=jnp.array(key, jnp.uint8))
    holding = s0.replace(grid=grid, agent=agent)
    assert int(stage(holding)) == 1
    made = chain_task.step(None, holding, jnp.array(4)).state  # PUTDOWN at (4, 4), by the ball
    assert int(stage(made)) == 2 and int(made.grid[4, 5, 0]) == c["STAR"]
    elsewhere = holding.replace(agent=agent.replace(direction=jnp.array(3)))  # facing (4, 2)
    dropped = chain_task.step(None, elsewhere, jnp.array(4)).state
    assert int(stage(dropped)) == 0 and int(dropped.grid[4, 2, 0]) == c["KEY"]
    # Progress through the first stage is complete once the key is held, partial before.
    progress = _stage_fn(chain_task, "_progress0")
    assert float(progress(holding)) == 1.0 and 0.0 <= float(progress(dropped)) < 1.0


# Today's genes of the tasks that list no stages (before stage hints existed).
BASE = ['pos', 'dir', 'pocket', 'front', 'step', 'phase', 'aim_ego', 'aim_dist', 'aim_flags',
        'path_ego', 'path_dist', 'view3', 'view5', 'view7', 'seen3', 'seen5', 'seen7',
        'obj_pick', 'rel_pick', 'ego_pick', 'dist_pick']
ROLE = ['obj_{}', 'rel_{}', 'ego_{}', 'dist_{}']
TERMS = ['sparse', 'success', 'approach', 'path', 'adjacent', 'facing', 'step']
GENES = {
    "gridworld-easy": (BASE + [f.format("other0") for f in ROLE], TERMS),
    "gridworld-medium": (BASE + [f.format("target") for f in ROLE] + ["pair"],
                         TERMS + ["pickup", "drop"]),
    "gridworld-hard": (BASE + [f.format(r) for r in ("target", "other0", "other1") for f in ROLE]
                       + ["pair"], TERMS + ["pickup", "drop"]),
}


@pytest.mark.parametrize("name", sorted(GENES))
def test_tasks_without_stages_are_offered_the_same_genes(name):
    hints = load_task(name).offline
    features, terms = GENES[name]
    assert xland_genes.feature_names(hints) == features
    assert list(xland_genes.reward_terms(hints)) == terms


def test_no_stages_or_one_stage_gives_the_same_proposals(chain_task, medium):
    bare = _without_stages(chain_task)
    assert not any(xland_genes.is_stage_gene(f) for f in xland_genes.feature_names(bare.offline))
    assert xland_genes.feature_names(bare.offline) == \
        [f for f in xland_genes.feature_names(chain_task.offline) if f not in STAGE_FEATURES]
    one = _without_stages(medium, stages=[{"bring": ("PYRAMID", "YELLOW"),
                                           "near": ("SQUARE", "GREEN")}])
    for evolve in ("joint", "reward", "obs"):
        a = [p.interface.observation for p in _proposals(medium, 12, evolve=evolve)]
        b = [p.interface.observation for p in _proposals(one, 12, evolve=evolve)]
        assert a == b


def test_malformed_stages_are_refused_with_the_stage_named(medium):
    for stage, words in (({"bring": ("PYRAMID", "YELLOW")}, "go together"),
                         ({"obtain": ("PYRAMID", "MAUVE")}, "stages[1]['obtain']"),
                         ({"fetch": ("PYRAMID", "YELLOW")}, "unknown keys")):
        hints = {**medium.offline, "stages": [{"obtain": ("PYRAMID", "YELLOW")}, stage]}
        with pytest.raises(ValueError) as e:
            xland_genes.feature_names(hints)
        assert words in str(e.value)
