"""A candidate's training is kept chunk by chunk: a stopped run takes it up where it was."""

import json

import jax
import numpy as np
import pytest
from conftest import TINY

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.jobs.evaluate import evaluate_job
from limen.core.store import RunStore
from limen.safety.program import Interface
from limen.core.task import load_task
from limen.training import checkpoint
from limen.training.config import config_for
from limen.training.evaluate import evaluate_interface

BUDGET = {**TINY, "chunks": 4, "seeds": 2}


class Stop(Exception):
    pass


def stop_after(chunks: int, heard: list):
    """A progress callback that stops the training once ``chunks`` chunks are done."""
    def progress(**m):
        if "point" in m:
            heard.append(m["chunk"])
            if m["chunk"] > chunks:
                raise Stop()  # before chunk ``chunks + 1`` is saved
    return progress


@pytest.fixture(scope="module")
def easy():
    t = load_task("gridworld-easy")
    return t, Interface(t.default_observation, t.default_reward), t.budget._replace(**BUDGET)


def test_a_stopped_training_goes_on_from_its_last_chunk(easy, tmp_path):
    task, interface, budget = easy
    ckpt, heard = tmp_path / "c0000.train", []
    stopped = evaluate_interface(task, interface, budget, checkpoint_dir=ckpt,
                                 progress=stop_after(2, heard))
    assert not stopped.ok and "Stop" in stopped.error and heard == [1, 2, 3]
    meta_at_2 = json.loads((ckpt / "meta.json").read_text())
    assert meta_at_2["chunk"] == 2 and len(meta_at_2["curves"]) == 2
    assert [p.name for p in ckpt.glob("*.npz")] == ["learner-0002.npz"]  # the last one only

    heard = []
    resumed = evaluate_interface(task, interface, budget, checkpoint_dir=ckpt,
                                 progress=stop_after(99, heard))
    assert resumed.ok and resumed.stage == "full", resumed.error
    assert heard == [3, 4]  # chunks 1 and 2 are not trained again
    assert resumed.resumed["chunk"] == 2 and resumed.resumed["chunks"] == 4
    assert resumed.curves[:2] == stopped.curves[:2]
    per_chunk = stopped.curves[0]["steps"]
    assert [c["steps"] for c in resumed.curves] == [per_chunk * i for i in (1, 2, 3, 4)]
    assert any("taken up at chunk 2 of 4" in n for n in resumed.notes)
    assert json.loads((ckpt / "meta.json").read_text())["chunk"] == 4
    # the timings are this job's; the seconds trained before the stop are in resumed
    assert resumed.timings["run_s"] < resumed.timings["total_s"]
    assert resumed.resumed["run_s"] == meta_at_2["run_s"] > 0


def test_a_checkpoint_of_another_training_is_not_taken_up(easy, tmp_path):
    task, interface, budget = easy
    ckpt = tmp_path / "c0000.train"
    evaluate_interface(task, interface, budget, checkpoint_dir=ckpt, progress=stop_after(1, []))
    heard = []
    other = evaluate_interface(task, interface, budget, seed=1, checkpoint_dir=ckpt,
                               progress=stop_after(99, heard))
    assert other.ok and other.resumed is None and heard == [1, 2, 3, 4]
    assert any("not taken up: its training differs" in n for n in other.notes)

    meta = json.loads((ckpt / "meta.json").read_text())
    (ckpt / "meta.json").write_text(json.dumps({**meta, "npz": "gone.npz"}))
    saved, why = checkpoint.load(ckpt, meta["fingerprint"])
    assert saved is None and why.startswith("unreadable")  # a torn checkpoint: from the start


def test_restore_puts_back_the_learner_and_keeps_the_fresh_episodes(easy):
    from limen.training.evaluate import _transitions
    from limen.safety.program import trace_interface
    from limen.training.trainer import make_trainer

    task, interface, budget = easy
    checked = trace_interface(interface, task.constants, lambda: _transitions(task))
    trainer = make_trainer(task, checked.get_observation, checked.compute_reward,
                           checked.obs_dim, budget, config_for(task))
    fresh = trainer.init(jax.random.split(jax.random.key(0), 2))
    other = trainer.init(jax.random.split(jax.random.key(7), 2))
    arrays = [checkpoint.host_array(x) for x in jax.tree.leaves(
        tuple(getattr(other, f) for f in checkpoint.LEARNER))]
    back = checkpoint.restore(fresh, arrays)
    same = lambda a, b: all(  # noqa: E731
        np.array_equal(checkpoint.host_array(x), checkpoint.host_array(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    assert same(back.params, other.params) and same(back.opt_state, other.opt_state)
    assert same(back.key, other.key) and back.key.dtype == other.key.dtype
    assert same(back.env_state, fresh.env_state) and not same(back.params, fresh.params)
    with pytest.raises(ValueError, match="saved arrays"):
        checkpoint.restore(fresh, arrays[:-1])
    with pytest.raises(ValueError, match="where the learner has"):
        checkpoint.restore(fresh, [a[..., :1] if a.ndim else a for a in arrays])


def test_a_resumed_run_takes_up_its_candidates_training(tmp_path):
    """The run's own path: the job ``Evolution`` gives keeps its checkpoint in
    pending/<id>.train/; after a stop the next run's worker goes on from it, and the
    finished candidate leaves nothing in pending/."""
    settings = Settings(task="gridworld-easy", iterations=0, budget=BUDGET)
    store = RunStore(tmp_path / "run")
    first = Evolution(settings, store)
    first.resume()
    record, _ = first.propose(0)
    job = first.job(record)
    assert job.checkpoint_dir == str(store.root / "pending" / "c0000.train")
    first.worker.close()
    stopped = evaluate_job(**job.to_json(), progress=stop_after(1, []))  # as a killed worker leaves it
    assert not stopped["ok"] and (store.root / "pending" / "c0000.train" / "meta.json").exists()

    again = Evolution(settings, store)
    again.resume()
    again.run()
    [done] = store.load()
    assert done["ok"] and done["resumed"]["chunk"] == 1, done
    assert not list((store.root / "pending").iterdir())


def test_limen_eval_checkpoint_goes_on_from_a_finished_chunk(easy, tmp_path, capsys):
    """``limen eval --checkpoint DIR``: the same command run again trains no chunk twice."""
    from limen.cli import main

    task, interface, _ = easy
    (tmp_path / "obs.py").write_text(interface.observation)
    (tmp_path / "reward.py").write_text(interface.reward)
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in BUDGET.items()]
    cmd = ["eval", "--task", "gridworld-easy", "--interface", str(tmp_path / "obs.py"),
           "--reward", str(tmp_path / "reward.py"), "--no-sandbox", "--checkpoint",
           str(tmp_path / "ckpt"), *flags]
    assert main(cmd) == 0
    first = capsys.readouterr().out
    assert first.count("steps per seed, success") == 4 and "taken up" not in first
    assert main(cmd) == 0
    again = capsys.readouterr().out
    assert "steps per seed, success" not in again  # every chunk was done already
    assert "note: training taken up at chunk 4 of 4" in again
    success = [line.split(" after ")[0] for line in first.splitlines()
               if line.startswith("gridworld-easy: success")]
    assert len(success) == 1 and success[0] in again  # the same result, read back
