"""The hacking check on synthetic curves; robust fitness and eval --longer at a tiny budget."""

import json
import os
import signal
import subprocess
import sys

import pytest

from conftest import TINY

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.training.hacking import annotate, collapse, describe, hacking_check
from limen.mutators.prompt import scores
from limen.core.store import RunStore


def curves(success, returns, seeds=2):
    """Checkpoints with the same curve for every seed (per-seed lists, as the trainer writes)."""
    return [{"eval_success": [s] * seeds, "train_return": [r] * seeds, "steps": 1000 * (i + 1),
             "entropy": [1.0] * seeds} for i, (s, r) in enumerate(zip(success, returns))]


COLLAPSE = curves([0.1, 0.6, 1.0, 0.4, 0.0], [1, 5, 12, 30, 40])
STEADY = curves([0.1, 0.5, 0.8, 0.9, 0.95], [1, 5, 8, 9, 9.5])


def test_a_collapsing_curve_is_flagged_with_its_evidence():
    check = hacking_check(COLLAPSE)
    assert check["collapsed"]
    assert check["mean"] == {"peak": 1.0, "peak_steps": 3000, "final": 0.0, "final_steps": 5000,
                             "return_at_peak": 12, "final_return": 40}
    assert [s["seed"] for s in check["seeds"]] == [0, 1]
    assert "peaked at 1.00 (3,000 steps) and fell to 0.00" in describe(check)


def test_a_steady_curve_is_not_flagged():
    assert hacking_check(STEADY) == {"collapsed": False, "drop": 0.3, "mean": None, "seeds": []}
    assert describe(hacking_check(STEADY)) == ""


def test_noise_under_the_threshold_is_not_a_collapse():
    noisy = curves([0.5, 0.75, 0.55, 0.78, 0.5], [1, 2, 3, 4, 5])  # falls 0.28 at most
    assert not hacking_check(noisy)["collapsed"]
    exactly = curves([0.5, 0.8, 0.5], [1, 2, 3])  # a drop of exactly 0.3 counts
    assert hacking_check(exactly)["collapsed"]


def test_a_collapse_while_the_return_falls_is_not_hacking():
    falling = curves([0.2, 0.9, 0.1], [5, 10, 2])  # the policy broke down on its own reward
    assert not hacking_check(falling)["collapsed"]
    flat = curves([0.2, 0.9, 0.1], [5, 10, 10.1])  # within float noise of the peak's return
    assert not hacking_check(flat)["collapsed"]


def test_one_collapsing_seed_flags_the_record_though_the_mean_does_not():
    c = [{"eval_success": [a, b], "train_return": [ra, rb], "steps": i}
         for i, (a, b, ra, rb) in enumerate([(0.2, 0.5, 1, 1), (0.3, 0.9, 2, 5),
                                             (0.9, 0.4, 3, 9)])]
    check = hacking_check(c)
    assert check["mean"] is None and check["collapsed"]
    assert [(s["seed"], s["peak"], s["final"]) for s in check["seeds"]] == [(1, 0.9, 0.4)]
    assert "seed 1's success peaked at 0.90" in describe(check)


def test_only_full_budget_records_are_checked_and_the_prompt_says_so():
    assert collapse([1.0], [1.0], [1]) is None  # one checkpoint: nothing to compare
    stopped = annotate({"ok": True, "stage": "cascade", "curves": COLLAPSE})
    assert "hacking" not in stopped
    rec = annotate({"ok": True, "stage": "full", "curves": COLLAPSE, "fitness": 0.0,
                    "per_seed": [0.0, 0.0], "obs_dim": 6, "reward_nodes": 9})
    assert rec["hacking"]["collapsed"]
    assert "warning: reward hacking: mean success peaked at 1.00" in scores(rec)
    steady = annotate({**rec, "curves": STEADY})
    assert "reward hacking" not in scores(steady)


class Recording:
    """A worker that passes jobs to a real one and keeps each job's budget; with
    ``no_time``, a job may not go on past its budget (as if its time limit were spent);
    with ``kill``, the worker process is killed as it starts to go on (as the sandbox
    stops a job whose chunk ran far past its estimate)."""

    def __init__(self, worker):
        self.worker, self.budgets, self.no_time, self.kill = worker, [], False, False
        self.stop_2x = False  # as Ctrl-C as a 2x job starts

    def run(self, fn, kwargs, on_progress=None, **kw):
        if self.stop_2x and kwargs["budget"]["full_steps"] > TINY["full_steps"]:
            raise KeyboardInterrupt
        self.budgets.append(dict(kwargs["budget"]))
        if self.no_time and kwargs.get("longer"):
            kwargs = {**kwargs, "longer": {**kwargs["longer"], "seconds": 0.0}}

        def heard(**m):
            if self.kill and m.get("stage") == "longer":
                os.kill(self.worker._proc.pid, signal.SIGKILL)
            on_progress(**m)
        return self.worker.run(fn, kwargs, on_progress=heard, **kw)

    def close(self):
        self.worker.close()


def _same_as_default(easy):
    from limen.mutators import Proposal
    from limen.safety.program import Interface

    class Again:
        name = "again"

        def propose(self, ctx):
            return Proposal(Interface(easy.default_observation, easy.default_reward), "again", {})
    return Again()


def test_robust_fitness_trains_twice_only_for_an_archive_entrant(tmp_path, easy):
    """And a run stopped as the 2x starts keeps the 1x: resumed, it trains only the 2x."""
    settings = Settings(task="gridworld-easy", iterations=1, budget=TINY, seconds=300,
                        fitness="robust")
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=_same_as_default(easy))
    evo.worker = Recording(evo.worker)
    evo.worker.stop_2x = True
    try:
        evo.resume()
        with pytest.raises(KeyboardInterrupt):  # the archive is empty: it enters, so 2x
            evo.step(0)
        assert [b["full_steps"] for b in evo.worker.budgets] == [1024]
    finally:
        evo.worker.close()
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=_same_as_default(easy))
    evo.worker = Recording(evo.worker)
    try:
        assert evo.resume() == [0, 1]
        default = evo.step(0)  # its 1x was kept in pending/: only the 2x trains
        assert [b["full_steps"] for b in evo.worker.budgets] == [2048]
        assert default["steps_per_seed"] == 1024 and len(default["curves"]) == 4
        assert default["steps_2x"] == 2048 and len(default["per_seed_2x"]) == TINY["seeds"]
        assert default["fitness"] == min(default["fitness_final"], default["fitness_2x"])
        # A perfect elite holds the cell: the same interface again cannot enter it.
        evo.archive.cells[evo.archive.cell(default["obs_dim"], default["reward_nodes"])] = \
            {**default, "id": "perfect", "fitness": 1.0}
        again = evo.step(1)
        assert [b["full_steps"] for b in evo.worker.budgets] == [2048, 1024]
        assert again["fitness_2x"] is None and again["fitness"] == again["fitness_final"]
    finally:
        evo.worker.close()
    stored = RunStore(tmp_path / "run").load()
    assert [r["fitness_2x"] is None for r in stored] == [False, True]
    assert all("hacking" in r for r in stored)  # both are full-budget records


def test_robust_fitness_goes_on_in_the_same_job_where_the_learning_rate_is_constant(
        tmp_path, easy):
    """No second compile and no second 1x training: the 2x result is the one a training
    from the start gives, to the bit; out of time, or stopped while it goes on, the job
    keeps its 1x and the 2x runs on its own."""
    settings = Settings(task="gridworld-easy", iterations=1, budget=TINY, seconds=300,
                        fitness="robust", ppo={"anneal_lr": False})
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=_same_as_default(easy))
    evo.worker = Recording(evo.worker)
    try:
        evo.restore()
        went_on = evo.step(0)
        assert [b["full_steps"] for b in evo.worker.budgets] == [1024]  # one job
        assert went_on["steps_2x"] == 2048 and went_on["timings"]["longer_s"] > 0
        assert went_on["steps_per_seed"] == 1024 and len(went_on["curves"]) == 4  # 1x as kept
        evo.archive.cells.clear()  # so the same interface enters again
        evo.worker.no_time = True
        again = evo.step(1)
        assert [b["full_steps"] for b in evo.worker.budgets] == [1024, 1024, 2048]
        assert any("stopped after 4 of 8 chunks" in n for n in again["notes"])
        evo.archive.cells.clear()
        evo.worker.no_time, evo.worker.kill = False, True
        killed = evo.step(2)  # the job is lost as it goes on; its 1x was told before
        assert evo.worker.budgets[3:] == [evo.worker.budgets[0], evo.worker.budgets[2]]
        assert any("2x training in the same job stopped (the worker process killed by signal 9"
                   in n for n in killed["notes"])
    finally:
        evo.worker.close()
    for key in ("fitness_final", "fitness_2x", "per_seed_2x", "hacking_2x", "curves_2x",
                "fitness"):
        assert went_on[key] == again[key] == killed[key], key
    assert killed["curves"] == went_on["curves"] and killed["steps_per_seed"] == 1024
    assert went_on["curves_2x"][:4] == went_on["curves"] and len(went_on["curves_2x"]) == 8
    assert went_on["fitness"] == min(went_on["fitness_final"], went_on["fitness_2x"])


def test_eval_longer_retrains_on_fresh_seeds(tmp_path, easy):
    from limen.safety.program import Interface, combine

    f = tmp_path / "default.py"
    f.write_text(combine(Interface(easy.default_observation, easy.default_reward), "default"))
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    r = subprocess.run([sys.executable, "-m", "limen.cli", "eval", "--task", "gridworld-easy",
                        "--interface", str(f), "--longer", "2", "--json", *flags],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "fresh seeds: jax.random.split(jax.random.key(1000), 2)" in r.stderr
    result = json.loads(r.stdout)  # --json: stdout holds the result alone, for jq and scripts
    assert result["steps_per_seed"] == 2048 and result["stage"] == "full"
    assert len(result["per_seed"]) == 2
    # each finished chunk was told as it came (a killed re-training keeps its curve so far)
    told = [line for line in r.stderr.splitlines() if " steps per seed, success " in line]
    n = len(result["curves"])
    assert len(told) == n and told[-1].startswith(f"full {n}/{n}: 2,048 steps per seed")
    assert "[" + " ".join(f"{s:.2f}" for s in result["per_seed"]) + "]" in told[-1]
    # gridworld PPO anneals its learning rate over the whole run: no 1x inside the 2x
    assert "at_budget" not in result and any("anneals" in n for n in result["notes"])
    bad = subprocess.run([sys.executable, "-m", "limen.cli", "eval", "--task", "gridworld-easy",
                          "--interface", str(f), "--longer", "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--longer needs a factor above 0" in bad.stderr


def test_an_unannealed_2x_training_passes_through_the_whole_1x_training(easy):
    """Where the learning rate is constant (Go1, Panda), a 2x re-training's checkpoint at
    the budget is the 1x training on the same seeds, to the bit: one run gives both."""
    from limen.training.evaluate import evaluate_interface, read_at_budget
    from limen.training.config import config_for
    from limen.training.plan import prefix_checkpoint
    from limen.safety.program import Interface

    iface = Interface(easy.default_observation, easy.default_reward)
    budget = easy.budget._replace(**TINY)
    cfg = config_for(easy, anneal_lr=False)
    c = prefix_checkpoint(budget, budget.longer(2), cfg)
    assert c == 4 and prefix_checkpoint(budget, budget.longer(2), config_for(easy)) is None
    one = evaluate_interface(easy, iface, budget, cfg, seed=1000)
    two = evaluate_interface(easy, iface, budget.longer(2), cfg, seed=1000)
    assert len(one.curves) == c and len(two.curves) == 2 * c
    assert two.curves[c - 1] == one.curves[-1]  # every metric, every seed
    assert two.curves[c]["value_loss"] != one.curves[-1]["value_loss"]  # it goes on
    read_at_budget(two, budget, budget.longer(2), cfg)  # what `limen eval --longer 2` reports
    assert two.at_budget == {"checkpoint": c, "steps": one.steps_per_seed,
                             "per_seed": one.per_seed, "fitness": one.fitness}
    for task in ("go1-push", "panda-track"):  # their budgets and PPO settings as shipped
        from limen.core.task import load_task
        t = load_task(task)
        assert prefix_checkpoint(t.budget, t.budget.longer(2), config_for(t)) == t.budget.chunks
