"""MAP-Elites binning, insertion and sampling."""

import random

from limen.core.archive import OBS_DIM_EDGES, REWARD_NODE_EDGES, Archive


def elite(i, fit, dim, nodes):
    return {"id": f"c{i:04d}", "fitness": fit, "obs_dim": dim, "reward_nodes": nodes}


def test_fixed_bin_edges():
    a = Archive()
    assert OBS_DIM_EDGES == (16, 32, 64, 128, 256) and REWARD_NODE_EDGES == (40, 80, 160, 320, 640)
    assert a.shape == (6, 6)
    assert a.cell(1, 0) == (0, 0)
    assert a.cell(15, 39) == (0, 0)
    assert a.cell(16, 40) == (1, 1)
    assert a.cell(98, 180) == (3, 3)
    assert a.cell(512, 5000) == (5, 5)


def test_bins_do_not_drift_with_what_was_added():
    a, b = Archive(), Archive()
    a.add(elite(0, 0.1, 500, 2000))
    assert a.cell(98, 180) == b.cell(98, 180)


def test_add_new_improved_kept():
    a = Archive()
    for e, said in [(elite(0, 0.2, 98, 85), "new"), (elite(1, 0.1, 100, 90), "kept"),
                    (elite(2, 0.2, 100, 90), "kept"),  # ties keep the incumbent
                    (elite(3, 0.5, 120, 100), "improved"), (elite(4, 0.0, 10, 10), "new")]:
        assert a.improves(e) == (said != "kept")  # asked before, as --fitness robust does
        assert a.add(e) == said
    assert {e["id"] for e in a.elites()} == {"c0003", "c0004"}
    s = a.stats()
    assert s["elites"] == 2 and s["best"] == 0.5 and abs(s["qd_score"] - 0.5) < 1e-9
    assert s["coverage"] == 2 / 36


def test_sample_is_a_tournament_and_deterministic():
    a = Archive()
    for i, (fit, dim) in enumerate([(0.9, 10), (0.1, 20), (0.2, 40), (0.3, 70)]):
        a.add(elite(i, fit, dim, 50))
    picks = [a.sample(random.Random(s))["id"] for s in range(200)]
    assert picks == [a.sample(random.Random(s))["id"] for s in range(200)]
    assert picks.count("c0000") > picks.count("c0001")  # better elites win more often
    assert picks.count("c0000") > 60
    assert set(picks) >= {"c0000", "c0003"}


def test_elites_that_never_succeeded_are_parents_only_while_none_has():
    a = Archive()
    a.add(elite(2, 0.0, 48, 109))  # stopped at the cascade
    assert a.sample(random.Random(0))["id"] == "c0002"  # nothing better yet
    a.add(elite(0, 0.3, 48, 56))
    a.add(elite(7, 0.0, 48, 168))
    assert {a.sample(random.Random(s))["id"] for s in range(200)} == {"c0000"}
    a.add(elite(8, 0.1, 100, 56))
    assert {a.sample(random.Random(s))["id"] for s in range(200)} == {"c0000", "c0008"}


def test_top_and_diverse():
    a = Archive()
    for i, (fit, dim) in enumerate([(0.9, 10), (0.1, 20), (0.2, 40), (0.3, 70)]):
        a.add(elite(i, fit, dim, 50))
    assert [e["id"] for e in a.top(2)] == ["c0000", "c0003"]
    d = a.diverse(random.Random(0), 5, exclude=["c0000", "c0003"])
    assert {e["id"] for e in d} == {"c0001", "c0002"}
