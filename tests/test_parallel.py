"""Several candidates at once: one worker per device, each candidate evaluated once,
results recorded as they finish through the same loop."""

from conftest import TINY
from test_evolve import GOOD, SYNTAX, Scripted

from limen.evolve import Evolution, Settings
from limen.parallel import worker_envs
from limen.sandbox import Worker
from limen.store import RunStore


def test_each_worker_gets_its_own_device():
    assert worker_envs(["0", "3"], 1) == [{"CUDA_VISIBLE_DEVICES": "0"},
                                          {"CUDA_VISIBLE_DEVICES": "3"}]
    assert worker_envs([], 3) == [{}, {}, {}]
    with Worker(env={"CUDA_VISIBLE_DEVICES": "3"}) as w:
        assert w.run("sandbox_jobs:environment", {"name": "CUDA_VISIBLE_DEVICES"}).value == "3"


def test_two_workers_evaluate_every_candidate_once_and_resume(tmp_path):
    settings = Settings(task="gridworld-easy", iterations=4, budget=TINY, seconds=300,
                        memory_mb=4000, devices=["0", "1"])  # JAX stays on the CPU here
    mutator = Scripted([GOOD, SYNTAX, GOOD, None])
    evo = Evolution(settings, RunStore(tmp_path / "run"), mutator=mutator)
    evo.run()
    records = RunStore(tmp_path / "run").load()
    assert sorted(r["id"] for r in records) == [f"c{i:04d}" for i in range(5)]
    by_id = {r["id"]: r for r in records}
    assert by_id["c0002"]["stage"] == "syntax" and by_id["c0004"]["stage"] == "mutate"
    trained = [r for r in records if r.get("ok")]
    assert len(trained) == 3 and all(r["fitness"] >= 0 for r in trained)
    assert {r["worker"]["CUDA_VISIBLE_DEVICES"] for r in trained} <= {"0", "1"}
    settings.iterations = 5  # resume: only the new iteration runs
    again = Evolution(settings, RunStore(tmp_path / "run"), mutator=Scripted([GOOD]))
    again.run()
    assert [r["id"] for r in RunStore(tmp_path / "run").load()][5:] == ["c0005"]
