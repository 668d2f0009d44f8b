"""The trainer: its outputs, and real learning on Easy at the task's own budget."""

import numpy as np
import pytest

from conftest import TINY

from limen.training.evaluate import evaluate_interface
from limen.safety.program import Interface


def test_outputs_per_seed_curves_and_cascade(easy):
    budget = easy.budget._replace(**{**TINY, "cascade_threshold": 1.01})
    r = evaluate_interface(easy, Interface(easy.default_observation, easy.default_reward), budget)
    assert r.ok and r.stage == "cascade" and r.passed_cascade is False
    assert len(r.per_seed) == TINY["seeds"]
    assert len(r.curves) == 2  # stopped after the cascade's chunks
    for key in ("eval_success", "train_success", "train_return", "entropy", "steps"):
        assert key in r.curves[0]
    assert np.shape(r.curves[0]["eval_success"]) == (TINY["seeds"],)
    assert r.timings["compile_s"] > 0 and r.timings["run_s"] > 0


@pytest.mark.slow
def test_default_interface_learns_easy_within_its_budget(easy):
    # The task's full budget (1 M steps), one seed to keep CI time in check.
    budget = easy.budget._replace(seeds=1, cascade_threshold=0.0)
    r = evaluate_interface(easy, Interface(easy.default_observation, easy.default_reward), budget)
    assert r.ok and r.stage == "full"
    assert r.steps_per_seed >= 1_000_000
    assert r.fitness >= 0.9, r.curves[-1]


def test_the_cascade_can_gate_on_episode_length(easy):
    # Success 1.01 is out of reach, so only a gate that reads eval_length passes it.
    budget = easy.budget._replace(**{**TINY, "cascade_threshold": 1.0,
                                     "cascade_metric": "eval_length"})
    r = evaluate_interface(easy, Interface(easy.default_observation, easy.default_reward), budget)
    assert r.ok and r.stage == "full" and r.passed_cascade is True, r.error
    assert np.mean(r.curves[0]["eval_length"]) >= 1.0
    bad = evaluate_interface(easy, Interface(easy.default_observation, easy.default_reward),
                             budget._replace(cascade_metric="train_return"))
    assert not bad.ok and "eval_success, eval_length" in bad.error


def test_an_error_gate_passes_at_or_below_its_threshold(easy):
    import dataclasses

    # error = episode length (>= 1): a gate that read it as "at or above" would pass this
    task = dataclasses.replace(easy, episode_error=lambda metric_sum, length: length)
    budget = easy.budget._replace(**{**TINY, "cascade_threshold": 0.5,
                                     "cascade_metric": "eval_error"})
    iface = Interface(easy.default_observation, easy.default_reward)
    r = evaluate_interface(task, iface, budget)
    assert r.ok and r.stage == "cascade" and r.passed_cascade is False, r.error
    np.testing.assert_allclose(r.curves[1]["eval_error"], r.curves[1]["eval_length"])
    bad = evaluate_interface(easy, iface, budget)  # a gridworld measures no error
    assert not bad.ok and "defines no episode_error" in bad.error
