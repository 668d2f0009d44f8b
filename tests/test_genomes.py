"""Genomes as data (limen/genomes/, ``limen evolve --batch G``): the library trainer gives a
genome the rendered program's φ and R, one compile serves every genome, the batch reads
the cascade per genome, and a killed batched run keeps every finished genome."""

import json
import os
import random
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from compiles import Compiles
from conftest import TINY

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.core.store import RunStore
from limen.genomes.engine import Batch
from limen.genomes.library import load_library
from limen.mutators.base import Proposal
from limen.safety.program import Interface, trace_interface
from limen.core.task import load_task
from limen.training.config import config_for
from limen.training.evaluate import _transitions, evaluate_interface

# A genome that learns gridworld-easy fast (the object's egocentric offset, approach
# shaping: success over 0.9 by 65k steps on both seeds), and one that cannot: it sees
# only the clock and is paid only a constant per step (about 0.2, chance).
SEEING = {"obs": ["aim_ego", "dir", "front"], "reward": {"sparse": 1.0, "approach": 0.5}}
BLIND = {"obs": ["step"], "reward": {"step": 0.01}}


def _random_genomes(lib, n, seed=0):
    rng = random.Random(seed)
    return [{"obs": rng.sample(lib.features, rng.randint(1, 4)),
             "reward": {t: rng.choice([0.1, 0.5, 2.0])
                        for t in rng.sample(lib.terms, rng.randint(1, min(4, len(lib.terms))))}}
            for _ in range(n)]


@pytest.mark.parametrize("name", ["gridworld-easy", "gridworld-chain", "reacher-reach"])
def test_the_library_gives_a_genome_its_rendered_programs_values(name):
    """On real states (random-action rollouts), φ's first obs_dim values and R equal the
    rendered program's: φ bit for bit on the gridworlds, else within float32 rounding
    (XLA compiles each gene's branch apart, and may fuse a multiply-add otherwise: a
    potential term γΦ(s')−Φ(s) differs in its last bits)."""
    task = load_task(name)
    trans = _transitions(task)
    lib = load_library(task, trans)
    lib.width = lib.full_dim  # every genome, however wide
    states, actions, nexts = trans
    exact = task.family == "xland"
    genomes = _random_genomes(lib, 4, seed=len(name))
    if exact and lib.family.stages(lib.hints):  # the chain's stage genes too
        genomes.append({"obs": ["stage", "stage_aim", "stage0_ego"],
                        "reward": {"stage_advance": 0.5, "stage1_progress": 0.5}})
    genes = jax.tree.map(lambda *x: np.stack(x), *[lib.genes(g) for g in genomes])

    @jax.jit
    def as_data(genes):  # every genome in one graph: the library's φ and R
        obs = jax.vmap(lambda s: lib.phi(s, genes))(states)
        return obs, jax.vmap(lambda s, a, n: lib.reward(s, a, n, genes))(states, actions, nexts)
    paid = 0.0
    for k, genome in enumerate(genomes):
        source = lib.family.render(genome, lib.hints)
        ordinary = trace_interface(Interface(source, source), task.constants, lambda: trans)
        want_obs, want_rew = jax.jit(lambda s, a, n: (
            jax.vmap(ordinary.get_observation)(s),
            jax.vmap(ordinary.compute_reward)(s, a, n)))(states, actions, nexts)
        obs, rew = as_data(jax.tree.map(lambda x: x[k], genes))
        d = ordinary.obs_dim
        assert int(genes.obs_dim[k]) == d and obs.shape[1] == lib.width
        assert not jnp.any(obs[:, d:]), "past the genome's own values φ must be zeros"
        if exact:
            np.testing.assert_array_equal(obs[:, :d], want_obs, err_msg=str(genome))
        else:
            np.testing.assert_allclose(obs[:, :d], want_obs, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(rew, want_rew, rtol=1e-5, atol=1e-6, err_msg=str(genome))
        paid += float(jnp.abs(want_rew).sum())
    assert paid > 0  # the rewards compared are not all zeros


def test_a_gene_the_library_lacks_is_a_clear_error(easy):
    lib = load_library(easy, _transitions(easy))
    with pytest.raises(ValueError, match="does not have"):
        lib.genes({"obs": ["view9"], "reward": {"sparse": 1.0}})
    assert lib.width == 192 < lib.full_dim
    wide = {"obs": ["seen7", "view7"], "reward": {"sparse": 1.0}}
    assert lib.obs_dim(wide) == 147 + 98
    with pytest.raises(ValueError, match="more than the 192"):
        lib.genes(wide)


def test_one_compile_serves_two_genomes(easy):
    compiles = Compiles()
    budget = easy.budget._replace(**TINY)
    batch = Batch(easy, budget, config_for(easy), 0, 2)
    first = [{"id": "a", "genome": SEEING}, {"id": "b", "genome": BLIND}]
    batch.assign(first)
    batch.chunk()
    compiles.on = True  # from here: new genomes in both slots, of other sizes and terms
    started = batch.assign([{"id": "c", "genome": {"obs": ["view5", "pos"],
                                                   "reward": {"approach": 0.1, "success": 1.0}}},
                            {"id": "d", "genome": {"obs": ["seen3"], "reward": {"step": 0.1}}}])
    metrics = batch.chunk()
    assert compiles.count == 0
    assert started == {0: {"ok": True, "obs_dim": 52}, 1: {"ok": True, "obs_dim": 27}}
    assert [len(m["eval_success"]) for m in metrics] == [budget.seeds] * 2
    # the ordinary path compiles each genome as its own program
    compiles.count = 0
    source = batch.library.family.render(BLIND, batch.library.hints)
    evaluate_interface(easy, Interface(source, source), budget)
    assert compiles.count > 0


class _Genomes:
    """A mutator that proposes the given genomes in turn, rendered as the offline one does."""

    name = "offline"

    def __init__(self, genomes):
        self.genomes = list(genomes)

    def propose(self, ctx):
        from limen.mutators.xland_genes import render
        genome = self.genomes.pop(0)
        source = render(genome, ctx.task.offline)
        return Proposal(Interface(source, source), "scripted genome", {"genome": genome})


# 64 updates of 128 envs x 16 steps: the cascade reads the curve at half of it.
LEARN = {"num_envs": 128, "num_steps": 16, "full_steps": 131072, "cascade_steps": 65536,
         "chunks": 4, "seeds": 2, "eval_episodes": 64, "cascade_threshold": 0.5}


def test_the_batch_stops_a_genome_at_the_cascade_while_the_others_go_on(tmp_path):
    """Two slots: the blind genome fails the cascade and its slot takes the next genome
    while the seeing one trains on to the full budget."""
    events = []
    settings = Settings(task="gridworld-easy", iterations=4, budget=LEARN, seconds=600,
                        memory_mb=6000, batch=2)
    wide = {"obs": ["seen7", "view7"], "reward": {"sparse": 1.0}}  # 245 values: over 192
    # The seeing genome paid by success alone: with the approach term, SEEING's curve can
    # peak and collapse before the cascade reads it (0.91, 0.83 at chunk 1, then 0.25,
    # 0.12, under XLA's classic CPU emitters), a reward hack our PPO finds; this one holds.
    steady = {**SEEING, "reward": {"sparse": 1.0}}
    evo = Evolution(settings, RunStore(tmp_path / "run"),
                    mutator=_Genomes([steady, BLIND, SEEING, wide]),
                    on_event=lambda kind, **d: events.append((kind, d)))
    evo.run()
    by_id = {r["id"]: r for r in RunStore(tmp_path / "run").load()}
    assert sorted(by_id) == ["c0000", "c0001", "c0002", "c0003", "c0004"]
    assert by_id["c0004"]["worker"] == "ordinary" and by_id["c0004"]["obs_dim"] == 245
    seeing, blind, third = by_id["c0001"], by_id["c0002"], by_id["c0003"]
    assert by_id["c0000"]["worker"] == "ordinary" and seeing["worker"] == "batch"
    assert blind["stage"] == "cascade" and blind["passed_cascade"] is False
    assert len(blind["curves"]) == 2 and blind["fitness"] < 0.5
    assert seeing["stage"] == "full" and len(seeing["curves"]) == 4
    assert seeing["fitness"] > blind["fitness"] + 0.2
    assert blind["obs_dim"] == 1 and seeing["obs_dim"] > 1  # each genome's own size
    # the third genome started in the blind one's slot before the seeing one finished
    chunks = [(d["id"], d.get("chunk")) for kind, d in events
              if kind == "stage" and d.get("stage") == "batched" and d.get("chunk")]
    assert chunks.index(("c0003", 1)) < chunks.index(("c0001", 4))
    assert third["stage"] in ("full", "cascade") and third["ok"]
    code = (tmp_path / "run" / "code" / "c0001.py").read_text()
    assert "genome" in code and "def get_observation" in code


def test_a_genome_learns_the_same_as_its_source_trained_the_ordinary_way(easy):
    """The genome trained as data and its rendered source trained as a program, same seeds
    and budget: the same success within seed noise."""
    budget = easy.budget._replace(**{**LEARN, "seeds": 3, "cascade_threshold": 0.0})
    cfg = config_for(easy)
    lib_batch = Batch(easy, budget, cfg, 0, 1)
    lib_batch.assign([{"id": "a", "genome": SEEING}])
    for _ in range(lib_batch.trainer.chunks):
        as_data = lib_batch.chunk()[0]
    source = lib_batch.library.family.render(SEEING, lib_batch.library.hints)
    as_code = evaluate_interface(easy, Interface(source, source), budget, cfg)
    a, b = np.mean(as_data["eval_success"]), as_code.fitness
    assert as_code.stage == "full" and min(a, b) > 0.5, (a, b)
    assert abs(a - b) < 0.15, (a, b)


def test_batch_refuses_what_it_cannot_do(tmp_path):
    r = subprocess.run([sys.executable, "-m", "limen.cli", "evolve", "--task", "gridworld-easy",
                        "--batch", "2", "--fitness", "robust", "--out", str(tmp_path / "r")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "with --fitness robust" in " ".join((r.stderr + r.stdout).split())
    assert not (tmp_path / "r").exists()  # refused before anything ran
    with pytest.raises(ValueError, match="save-policies"):
        Settings(task="gridworld-easy", batch=2, save_policies=True)


def test_a_batched_run_killed_mid_batch_resumes_losing_no_finished_genome(tmp_path):
    out = tmp_path / "run"
    flags = ["--num-envs", "64", "--num-steps", "16", "--full-steps", "16384",
             "--cascade-steps", "8192", "--chunks", "4", "--seeds", "1", "--eval-episodes", "8",
             "--cascade-threshold", "0"]
    cmd = [sys.executable, "-m", "limen.cli", "evolve", "--task", "gridworld-easy",
           "--iterations", "3", "--batch", "2", "--out", str(out), *flags]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    log, pending = out / "candidates.jsonl", out / "pending"
    deadline = time.monotonic() + 400
    while time.monotonic() < deadline:  # a genome finished, others still in the batch
        lines = log.read_text().splitlines() if log.exists() else []
        records = [json.loads(x) for x in lines]
        waiting = {p.stem for p in pending.iterdir()} if pending.exists() else set()
        # (a pending file outlives its record by a moment: the store clears it after)
        if any(x.get("worker") == "batch" for x in records) and waiting - {
                x["id"] for x in records}:
            break
        assert proc.poll() is None, "the run ended before it could be killed"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = [json.loads(x) for x in log.read_text().splitlines()]
    in_flight = sorted({p.stem for p in pending.iterdir()} - {x["id"] for x in before})
    assert in_flight and len(before) < 4
    r = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    after = [json.loads(x) for x in log.read_text().splitlines()]
    ids = [x["id"] for x in after]
    assert sorted(ids) == [f"c{i:04d}" for i in range(4)], ids  # each once
    assert after[:len(before)] == before  # the finished ones kept as they were
    assert set(in_flight) <= {x["id"] for x in after[len(before):]}
    assert not any(pending.iterdir())
