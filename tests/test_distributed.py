"""The claim/grant/heartbeat protocol: each job evaluated once, reassigned when its holder
goes silent, duplicates ignored, forged results and heartbeats counted and dropped.
Plain Python, no ROS."""

import numpy as np

from limen.evolution.distributed import Claimant, Dispatcher
from limen.robot.phi import FrameAssembler


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def route(dispatcher, claimants, msgs):
    """Deliver dispatcher messages to every claimant, claims back, until quiet."""
    started = []
    while msgs:
        replies = []
        for m in msgs:
            for c in claimants:
                if m["type"] == "offer":
                    replies.append(c.on_offer(m))
                elif m["type"] == "grant":
                    job, nxt = c.on_grant(m)
                    if job:
                        started.append((c.node, job["job"]))
                    replies.append(nxt)
                elif m["type"] == "done":
                    replies.append(c.on_done(m))
        msgs = [dispatcher.claim(r) for r in replies if r]
        msgs = [m for m in msgs if m]
    return started


def test_first_claimant_wins_and_the_other_takes_the_next_job():
    clock = Clock()
    d = Dispatcher(timeout_s=5, clock=clock)
    a, b = Claimant("a"), Claimant("b")
    started = route(d, [a, b], [d.offer("c0", {"x": 0}), d.offer("c1", {"x": 1})])
    assert sorted(j for _, j in started) == ["c0", "c1"]
    assert {n for n, _ in started} == {"a", "b"}  # one job each, neither twice
    assert d.jobs["c0"].attempts == d.jobs["c1"].attempts == 1


def test_silent_holder_is_reassigned_and_late_results_are_ignored():
    clock = Clock()
    d = Dispatcher(timeout_s=5, reoffer_s=2, clock=clock)
    a, b = Claimant("a"), Claimant("b")
    started = route(d, [a], [d.offer("c0", {})])
    assert started == [("a", "c0")]
    clock.t = 3
    d.heartbeat({"job": "c0", "node": "a"})
    clock.t = 7  # 4 s since a's last beat: still held
    assert [m["type"] for m in d.tick()] == []
    clock.t = 8.5  # a is silent past the timeout (it died): revoked and offered again
    msgs = d.tick()
    assert [m["type"] for m in msgs] == ["revoke", "offer"] and d.reassigned == 1
    started = route(d, [b], msgs)
    assert started == [("b", "c0")]
    assert d.result({"type": "result", "job": "c0", "node": "b", "result": {}})
    assert not d.result({"type": "result", "job": "c0", "node": "a", "result": {}})
    assert not d.result({"type": "result", "job": "c0", "node": "b", "result": {}})
    assert d.duplicates == 2
    assert not d.result({"type": "result", "job": "c9", "node": "b", "result": {}})
    assert d.duplicates == 2 and d.forged == 1  # c9 was never granted to anyone
    assert d.claim({"type": "claim", "job": "c0", "node": "a"}) == {"type": "done", "job": "c0"}


def test_result_from_a_node_never_granted_is_refused():
    d = Dispatcher(clock=Clock())
    d.offer("c0", {})
    assert not d.result({"type": "result", "job": "c0", "node": "x", "result": {}})
    assert d.open() == ["c0"]


def test_forged_results_and_heartbeats_are_counted_and_dropped():
    clock = Clock()
    d = Dispatcher(timeout_s=5, reoffer_s=100, clock=clock)
    a, b = Claimant("a"), Claimant("b")
    offers = [d.offer(j, {}) for j in ("c0", "c1", "c2")]
    started = dict(route(d, [a, b], offers))
    held_by_a = started["a"]
    held_by_b = started["b"]
    (ungranted,) = {"c0", "c1", "c2"} - {held_by_a, held_by_b}
    forged = [{"job": held_by_a, "node": "b"},  # another node's job
              {"job": ungranted, "node": "a"},  # offered, never granted
              {"job": "c9", "node": "a"},  # never offered
              {"job": ["c0"], "node": "a"}, {"job": held_by_a, "node": None}, {"job": held_by_a}]
    for n, m in enumerate(forged, 1):
        assert not d.result({"type": "result", "result": {"ok": True, "fitness": 1.0}, **m})
        assert d.forged == n
    assert d.last_forged.endswith(": granted to a")
    assert sorted(d.open()) == ["c0", "c1", "c2"] and d.jobs[held_by_a].holder == "a"
    assert d.claim({"type": "claim", "job": held_by_a, "node": ["a"]}) is None
    assert d.forged == len(forged) + 1
    # b beats for a's job while a is silent: not a's beat, so a's grant still lapses
    for t in range(1, 7):
        clock.t = t
        assert not d.heartbeat({"type": "heartbeat", "job": held_by_a, "node": "b"})
        assert d.heartbeat({"type": "heartbeat", "job": held_by_b, "node": "b"})
    assert d.forged == len(forged) + 7
    assert [(m["type"], m["job"]) for m in d.tick()] == [("revoke", held_by_a),
                                                          ("offer", held_by_a)]
    # a's late beat (it was granted the job: no forgery) renews nothing
    assert not d.heartbeat({"type": "heartbeat", "job": held_by_a, "node": "a"})
    assert d.forged == len(forged) + 7
    assert not d.result({"type": "result", "job": held_by_b, "node": "b", "result": "1.0"})
    assert d.forged == len(forged) + 8 and held_by_b in d.open()
    assert d.result({"type": "result", "job": held_by_a, "node": "a", "result": {}})


def test_a_forged_result_leaves_the_run_directory_unchanged(tmp_path):
    """Three candidates offered by the evolution driver, two granted; results forged for
    them reach neither candidates.jsonl nor the archive; the holder's own result does."""
    from limen.evolution.distributed import DistributedEvolution
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.core.store import RunStore

    store = RunStore(tmp_path / "run")
    evo = Evolution(Settings(task="gridworld-easy", mutator="offline", iterations=2), store)
    driver = DistributedEvolution(evo, Dispatcher(clock=Clock()), parallel=3, rollout=False)
    driver.start()
    offers = [m for m in driver.pump() if m["type"] == "offer"]
    assert len(offers) == 3
    started = dict(route(driver.dispatcher, [Claimant("sim-a"), Claimant("sim-b")], offers))
    held_by_a = started["sim-a"]
    (ungranted,) = {m["job"] for m in offers} - set(started.values())

    def files():
        return {p.relative_to(store.root): p.read_bytes() for p in store.root.rglob("*")
                if p.is_file()}

    before = files()
    elite = {"ok": True, "stage": "full", "fitness": 1.0, "per_seed": [1.0], "obs_dim": 3}
    for job, node in [(held_by_a, "sim-b"), (held_by_a, "sim-x"), (ungranted, "sim-a"),
                      ("c0099", "sim-a")]:
        assert not driver.on_result({"type": "result", "job": job, "node": node,
                                     "result": elite})
    assert files() == before and store.log.read_bytes() == b""
    assert evo.records == [] and evo.best() is None
    assert not (store.root / "best_interface.py").exists()
    status = driver.status()
    assert status["forged"] == 4 and status["pending"] == sorted(m["job"] for m in offers)
    # The holder's own result: what sim_node sends when a job raised; a result naming
    # other code does not rewrite the record's.
    proposed = driver.pending[held_by_a]["observation"]
    assert driver.on_result({"type": "result", "job": held_by_a, "node": "sim-a", "result": {
        "ok": False, "stage": "sim", "error": "RuntimeError: x", "failure": "error",
        "observation": "def get_observation(state):\n    return 0\n"}})
    (line,) = store.load()
    assert line["id"] == held_by_a and line["evaluated_by"] == "sim-a"
    assert line["observation"] == proposed and line["stage"] == "sim"
    assert driver.status()["forged"] == 4
    # Resumed by a new process: the same (latched) result again is a duplicate, not forged
    evo2 = Evolution(Settings(task="gridworld-easy", mutator="offline", iterations=2), store)
    again = DistributedEvolution(evo2, Dispatcher(clock=Clock()), parallel=3, rollout=False)
    again.start()
    assert not again.on_result({"type": "result", "job": held_by_a, "node": "sim-a",
                                "result": {"ok": False}})
    assert again.status()["duplicates"] == 1 and again.status()["forged"] == 0
    assert len(store.load()) == 1


def test_unclaimed_offers_are_repeated_for_late_workers():
    clock = Clock()
    d = Dispatcher(reoffer_s=2, clock=clock)
    d.offer("c0", {})
    clock.t = 1
    assert d.tick() == []
    clock.t = 2.5
    assert [m["job"] for m in d.tick()] == ["c0"]


def test_claimant_holds_one_job_and_retries_a_lost_claim():
    c = Claimant("a")
    assert c.on_offer({"type": "offer", "job": "c0", "payload": {}})["job"] == "c0"
    assert c.on_offer({"type": "offer", "job": "c1", "payload": {}}) is None  # claiming c0
    assert c.on_claim_lost()["job"] == "c0"
    job, nxt = c.on_grant({"type": "grant", "job": "c0", "node": "a"})
    assert job["job"] == "c0" and nxt is None and c.busy == "c0"
    assert c.finish("c0")["job"] == "c1"


def test_frame_assembler_drops_bad_input_and_keeps_going():
    fields = {"qpos": ((3,), np.dtype("float64")), "step": ((), np.dtype("int32"))}
    f = FrameAssembler(fields, max_skew_s=0.5)
    assert f.add("qpos", [1.0, 2.0], 0.0)[1].startswith("qpos: 2 values")
    assert f.add("qpos", [1.0, np.nan, 0.0], 0.0)[1] == "qpos: NaN or inf"
    assert f.add("what", [1], 0.0)[1] == "unknown"
    assert f.add("qpos", [1.0, 2.0, 3.0], 0.0) == (None, None)
    frame, why = f.add("step", [4], 1.0)  # qpos is 1 s old: stale
    assert frame is None and why.startswith("stale")
    frame, why = f.add("qpos", [1.0, 2.0, 3.0], 1.1)  # completes with the kept step 4
    assert why is None and frame["step"].shape == () and int(frame["step"]) == 4
    assert frame["qpos"].tolist() == [1, 2, 3]
    assert f.counts == {"frames": 1, "bad_length": 1, "nonfinite": 1, "stale": 1,
                        "superseded": 0, "unknown": 1, "late": 0, "incomplete": 0,
                        "clock_reset": 0}


def test_robust_fitness_over_the_protocol_goes_on_in_the_job_or_offers_a_2x_job(tmp_path, easy):
    """--fitness robust through the driver: with a constant learning rate the sim goes on
    to 2x in the same job; out of time there, the driver offers ``<id>-2x`` (again, after
    a restart: the 1x waits in pending/) and finishes the record when it returns. Both
    give the 2x a local run gives, to the bit."""
    from conftest import TINY

    from limen.jobs import sim as sim_jobs
    from limen.evolution.distributed import DistributedEvolution
    from limen.evolution.evolve import Evolution
    from limen.core.settings import Settings
    from limen.mutators import Proposal
    from limen.safety.program import Interface
    from limen.safety.sandbox import Worker
    from limen.core.store import RunStore

    class Again:
        name = "again"

        def propose(self, ctx):
            return Proposal(Interface(easy.default_observation, easy.default_reward), "again", {})

    settings = Settings(task="gridworld-easy", iterations=1, budget=TINY, seconds=300,
                        fitness="robust", ppo={"anneal_lr": False})

    def driven():
        evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=Again())
        d = DistributedEvolution(evo, Dispatcher(clock=Clock()), parallel=1, rollout=False)
        d.start()
        return evo, d

    evo, driver = driven()
    sim, worker, offered = Claimant("sim-a"), Worker(), []

    def serve(no_time=False):
        """One job, as sim_node runs it."""
        (offer,) = [m for m in driver.pump() if m["type"] == "offer"]
        offered.append(offer)
        ((_, job),) = route(driver.dispatcher, [sim], [offer])
        payload = offer["payload"]
        if no_time:
            payload = {**payload, "longer": {**payload["longer"], "seconds": 0.0}}
        result = sim_jobs.evaluate(payload, worker)
        assert driver.on_result({"type": "result", "job": job, "node": "sim-a",
                                 "result": result})
        sim.finish(job)

    try:
        serve()
        (went_on,) = evo.records
        evo.archive.cells.clear()  # so the same interface enters again
        serve(no_time=True)
        assert len(evo.records) == 1 and driver.status()["pending"] == ["c0001-2x"]
        evo, driver = driven()  # the driver stopped and started again: the 1x was kept
        evo.archive.cells.clear()
        serve()
    finally:
        worker.close()
    assert [m["job"] for m in offered] == ["c0000", "c0001", "c0001-2x"]
    assert offered[2]["payload"]["budget"]["full_steps"] == 2 * TINY["full_steps"]
    assert "longer" not in offered[2]["payload"]  # the 2x job trains from the start
    again = evo.records[1]
    assert again["evaluated_by"] == again["evaluated_2x_by"] == "sim-a"
    assert not (tmp_path / "run" / "pending" / "c0001.json").exists()
    assert any("stopped after 4 of 8 chunks" in n for n in again["notes"])
    assert went_on["steps_2x"] == 2048 and went_on["timings"]["longer_s"] > 0
    for key in ("fitness_final", "fitness_2x", "per_seed_2x", "curves_2x", "fitness"):
        assert went_on[key] == again[key], key
    assert [r["id"] for r in RunStore(tmp_path / "run").load()] == ["c0000", "c0001"]
    assert driver.finished
