"""The offline mutator on the MuJoCo tasks: proposals that pass the checks on real states.

Real states come from each task's native MuJoCo simulator (random actions from the
task's own reset states), rebuilt by ``task.state_from_raw`` as a robot or a bag
replay would: that costs seconds, where compiling an MJX rollout costs minutes. Every
proposal goes through every check stage (shape, jit, finite) on those states.
"""

import random
import time

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import jax  # noqa: E402

from limen.mutators import MutationContext, make_mutator  # noqa: E402
from limen.mutators import mujoco_genes as genes  # noqa: E402
from limen.safety.program import Interface, load_function, run_checks, trace_interface  # noqa: E402
from limen_tasks import go1_push, panda_track  # noqa: E402

PROPOSALS = 50


def native_transitions(task, episodes=2, steps=80, seed=0):
    """(states, actions, next_states), batched, from random-action native rollouts."""
    rng = np.random.default_rng(seed)
    sim = task.native()
    before, actions, after = [], [], []
    for e in range(episodes):
        raw = sim.reset(task.reset(jax.random.key(seed + e)))
        for _ in range(steps):
            a = rng.uniform(-1, 1, task.action_dim)
            nxt, done = sim.step(a)
            before.append(raw), actions.append(a), after.append(nxt)
            raw = nxt
            if done:
                break
    def stack(rows):
        return task.state_from_raw({k: np.stack([r[k] for r in rows]) for k in rows[0]})
    return stack(before), np.stack(actions).astype(np.float32), stack(after)


@pytest.fixture(scope="module", params=["go1-push", "panda-track"])
def case(request):
    task = {"go1-push": go1_push, "panda-track": panda_track}[request.param].make()
    return task, native_transitions(task)


def _checked(task, source, trans):
    return trace_interface(Interface.from_text(source), task.constants, lambda: trans)


def _code(source):
    return [line for line in source.splitlines() if not line.lstrip().startswith("#")]


def test_every_proposal_passes_the_checks_and_changes_the_parent(case):
    task, trans = case
    m = make_mutator("offline")
    default = {"id": "c0000", "meta": {}, "fitness": 0.0,
               "code": genes.render(genes.default_genome(task.offline), task.offline)}
    # parents: the default, then a few mutants of it (each drawn from its own parent)
    parents, rng = [default], random.Random(1)
    for i in range(4):
        p = m.propose(MutationContext(task, parents[-1], rng=rng))
        parents.append({"id": f"c{i + 1}", "meta": p.meta, "fitness": 0.1 * i,
                        "code": p.interface.observation})
    t0, dims, terms = time.monotonic(), set(), set()
    for i in range(PROPOSALS):
        parent = parents[0] if i < 10 else parents[1 + i % 4]
        p = m.propose(MutationContext(task, parent, top=parents[1:], rng=random.Random(i)))
        src = p.interface.observation
        assert p.interface.reward == src and p.note and "no-op" not in p.note
        assert _code(src) != _code(parent["code"]), (p.note, parent["id"])
        assert _code(src) != _code(task.default_observation)
        c = _checked(task, src, trans)
        assert c.obs_dim == genes.obs_size(p.meta["genome"], task.offline), p.meta["genome"]
        assert run_checks(c, *trans) == [], p.meta["genome"]  # jit + finite: ~0.1 s each
        dims.add(c.obs_dim)
        terms |= set(p.meta["genome"]["reward"])
    assert len(dims) > 5 and len(terms) > 5  # the proposals really vary
    print(f"{task.name}: {PROPOSALS} proposals checked in {time.monotonic() - t0:.1f} s")


def test_default_genome_is_the_tasks_default_interface(case):
    task, trans = case
    ours = _checked(task, genes.render(genes.default_genome(task.offline), task.offline), trans)
    theirs = trace_interface(Interface(task.default_observation, task.default_reward),
                             task.constants, lambda: trans)
    obs = [np.asarray(jax.vmap(c.get_observation)(trans[0])) for c in (ours, theirs)]
    rew = [np.asarray(jax.vmap(c.compute_reward)(*trans)) for c in (ours, theirs)]
    np.testing.assert_array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(rew[0], rew[1])


def test_all_features_and_terms_at_once_match_their_declared_sizes(case):
    task, trans = case
    h = task.offline
    genome = {"obs": genes.feature_names(h), "reward": genes.reward_terms(h)}
    c = _checked(task, genes.render(genome, h), trans)
    assert c.obs_dim == genes.obs_size(genome, h) > 60
    assert run_checks(c, *trans) == []
    for name, (size, _) in h["features"].items():  # each feature alone
        one = {"obs": [name], "reward": {"success": 1.0}}
        assert _checked(task, genes.render(one, h), trans).obs_dim == size, name


def test_potential_terms_pay_nothing_over_a_loop(case):
    # gamma * P(s') - P(s) with gamma 1: going s -> s' -> s earns exactly zero.
    task, trans = case
    h = {**task.offline, "gamma": 1.0}
    potentials = [t for t, spec in h["terms"].items() if isinstance(spec[1], dict)]
    assert potentials
    s, a, n = trans
    for t in potentials:
        c = _checked(task, genes.render({"obs": ["joint_pos"], "reward": {t: 1.0}}, h), trans)
        there = np.asarray(jax.vmap(c.compute_reward)(s, a, n))
        back = np.asarray(jax.vmap(c.compute_reward)(n, a, s))
        assert np.abs(there).max() > 1e-4, t  # it does pay for progress
        np.testing.assert_allclose(there + back, 0.0, atol=1e-6)


def test_helpers_agree_with_the_state(case):
    task, trans = case
    src = genes.render(genes.default_genome(task.offline), task.offline)
    one = jax.tree.map(lambda x: x[5], trans[0])
    if task.name == "panda-track":  # the target predicted 0 s ahead is the target
        target_at = load_function(src, "helpers", "target_at", task.constants)
        np.testing.assert_allclose(target_at(one.info, 0.0), one.info["target_pos"], atol=1e-5)
    else:  # the body-frame offset keeps the distance
        body_xy = load_function(src, "helpers", "body_xy", task.constants)
        np.testing.assert_allclose(np.linalg.norm(body_xy(one.info)),
                                   np.linalg.norm(one.info["pos_xy"]), rtol=1e-5)


def test_bad_genomes_and_hints_are_refused_clearly(case):
    task, _ = case
    with pytest.raises(ValueError, match="hints do not define"):
        genes.render({"obs": ["joint_pos", "x_ray"], "reward": {"success": 1.0}}, task.offline)
    with pytest.raises(ValueError, match="'features'"):
        genes.feature_names({})
