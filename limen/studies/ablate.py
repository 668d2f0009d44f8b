"""``limen ablate``: the paper's configurations with one budget and one mutator.

Each configuration is an ordinary run directory under the ablation folder, run by the
same :class:`limen.evolution.evolve.Evolution` as ``limen evolve`` (so each resumes like it):

    default   the task's default interface only (iteration 0)
    reward    R evolves, φ stays the default            (--evolve reward)
    obs       φ evolves, R stays the default sparse one  (--evolve obs)
    joint     both evolve                                (--evolve joint)
    iid       N independent replies to the default prompt, no feedback (--iid N)

Iteration 0 (the default interface, same seed and budget everywhere) is trained once
and its record copied into the other runs (``copied_from``). Then each configuration's
best is re-trained on fresh seeds (``retrain/<config>.json``,
kept across resumes) and the comparison is written: ``ablation.json``, ``ablation.md``
and ``ablation.png`` (mean ± std success, the paper's headline figure).
"""

from __future__ import annotations

import base64
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from limen.evolution.evolve import Evolution
from limen.core.settings import Settings
from limen.jobs.evaluate import run_job
from limen.core.record import trained_default
from limen.core.store import RunStore, atomic_write

CONFIGS = ("default", "reward", "obs", "joint", "iid")
FRESH_SEEDS = 1000  # re-training uses key(seed + this), as `limen eval --longer`


def config_settings(base: Settings, config: str, iid_n: int) -> Settings:
    if config == "default":
        return replace(base, iterations=0)
    if config in ("reward", "obs", "joint"):
        return replace(base, evolve=config)
    if config == "iid":
        return replace(base, evolve="joint", iid=True, iterations=iid_n)
    raise ValueError(f"unknown configuration {config!r}: {', '.join(CONFIGS)}")


class Ablation:
    """The ablation folder: its settings, its runs, the re-trainings and the table."""

    def __init__(self, folder, base: Settings | None = None, configs=CONFIGS,
                 iid_n: int | None = None, retrain_seeds: int = 10):
        self.folder = Path(folder)
        self.meta = self.folder / "ablation-settings.json"
        if base is None:  # resume: everything comes from the folder
            if not self.meta.is_file():
                raise ValueError(f"no ablation at {folder} (no ablation-settings.json)")
            saved = json.loads(self.meta.read_text())
            base, configs = Settings(**saved["settings"]), saved["configs"]
            iid_n, retrain_seeds = saved["iid_n"], saved["retrain_seeds"]
        for c in configs:
            config_settings(base, c, 1)  # an unknown name fails before anything runs
        if retrain_seeds < 1:
            raise ValueError("--retrain-seeds needs at least 1 seed")
        self.base, self.configs = base, list(configs)
        self.iid_n = base.iterations if iid_n is None else iid_n
        self.retrain_seeds = retrain_seeds

    def exists(self) -> bool:
        return self.meta.is_file()

    def save(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write(self.meta, json.dumps(
            {"settings": asdict(self.base), "configs": self.configs, "iid_n": self.iid_n,
             "retrain_seeds": self.retrain_seeds}, indent=2) + "\n")

    def evolution(self, config: str, mutator=None, on_event=None) -> Evolution:
        """The configuration's run, new or resumed with the settings it was started with."""
        store = RunStore(self.folder / config)
        settings = config_settings(self.base, config, self.iid_n)
        if store.exists():
            settings = Settings.of_run(store)
        return Evolution(settings, store, mutator=mutator, on_event=on_event)

    def share_default(self, config: str, evo: Evolution) -> None:
        """Iteration 0 of every configuration trains the same thing (the default interface,
        same seed, budget and trainer): a run that lacks it gets a copy of an earlier
        configuration's record, stored by the same ``Evolution.finish``."""
        same = ("task", "seed", "budget", "ppo", "fitness")
        evo.restore()
        if evo.records:
            return
        for other in self.configs[:self.configs.index(config)]:
            store = RunStore(self.folder / other)
            if not store.exists() or any(store.settings().get(k) != getattr(evo.s, k)
                                         for k in same):
                continue
            first = trained_default(store.load())
            if first is not None:
                copy = {**first, "copied_from": f"{other}/{first['id']}", "seconds": 0.0}
                evo.prepare(copy)  # its code file, as for a trained candidate
                evo.finish(copy, None)
                return

    def retrain_budget(self) -> dict:
        from limen.core.task import load_task

        b = self.base.budget_on(load_task(self.base.task))
        return b._replace(seeds=self.retrain_seeds, cascade_threshold=0.0)._asdict()

    def retrain(self, config: str, evo: Evolution, worker=None) -> dict:
        """The configuration's best on fresh seeds at the full budget (kept on disk)."""
        path = self.folder / "retrain" / f"{config}.json"
        best = evo.best()
        if best is None:
            return {"config": config, "best_id": None, "result": None}
        if path.is_file():
            saved = json.loads(path.read_text())
            if (saved["best_id"], saved["observation"], saved["reward"]) == \
                    (best["id"], best["observation"], best["reward"]):
                return saved
        seed = self.base.seed + FRESH_SEEDS
        budget = self.retrain_budget()
        # its job in the run, on fresh seeds at the full budget: no policy kept, no 2x
        job = replace(evo.job(best), budget=budget, seed=seed, policy_dir=None, longer=None,
                      checkpoint_dir=None)
        trainer = worker or evo.new_worker()
        try:
            result = run_job(trainer, job,  # kept as JSON in retrain/<config>.json
                             on_progress=lambda **m: evo.emit("stage", id=best["id"], **m)
                             ).to_json()
        finally:
            trainer.close()
        out = {"config": config, "best_id": best["id"], "run_best": best["fitness"],
               "observation": best["observation"], "reward": best["reward"],
               "seed": seed, "budget": budget, "result": result}
        path.parent.mkdir(exist_ok=True)
        atomic_write(path, json.dumps(out) + "\n")
        return out

    def row(self, retrained: dict) -> dict:
        res = retrained.get("result") or {}
        per_seed = (res.get("per_seed") or []) if res.get("ok") else []
        return {"config": retrained["config"], "run": retrained["config"],
                "best_id": retrained.get("best_id"), "run_best": retrained.get("run_best"),
                "per_seed": per_seed,
                "mean": float(np.mean(per_seed)) if per_seed else None,
                "std": float(np.std(per_seed)) if per_seed else None,
                "error": None if res.get("ok") or not res else res.get("error")}

    def write_table(self, rows: list[dict]) -> dict:
        from limen.report import figures

        data = {"task": self.base.task, "mutator": self.base.mutator,
                "iterations": self.base.iterations, "iid_n": self.iid_n,
                "budget": self.retrain_budget(), "retrain_seeds": self.retrain_seeds,
                "retrain_seed": self.base.seed + FRESH_SEEDS, "rows": rows}
        atomic_write(self.folder / "ablation.json", json.dumps(data, indent=2) + "\n")
        atomic_write(self.folder / "ablation.md", markdown(data))
        chart = base64.b64decode(figures.ablation_chart(rows))
        (self.folder / "ablation.png").write_bytes(chart)
        return data

    def run(self, mutator_for=None, on_event_for=None, say=None) -> dict:
        """Every configuration (resumed where it stopped), the re-trainings, the table.
        ``mutator_for(config)``, ``on_event_for(config, settings)`` and ``say(line)`` are
        optional."""
        say = say or (lambda line: None)
        self.save()
        rows, shared = [], None
        try:
            for config in self.configs:
                evo = self.evolution(config)
                if on_event_for is not None:
                    evo.emit = on_event_for(config, evo.s)
                if mutator_for is not None:
                    evo.mutator = mutator_for(config)
                # one process, warm caches; on a GPU it allocates as it goes, so the
                # next configuration's parallel workers still get their shares
                shared = shared or _KeepOpen(evo.new_worker(_shared_env(evo.s.devices)))
                evo.worker = shared
                self.share_default(config, evo)
                evo.run()
                best = evo.best()
                if best is not None:
                    say(f"{config}: re-training its best {best['id']} on "
                        f"{self.retrain_seeds} fresh seeds")
                rows.append(self.row(self.retrain(config, evo, shared)))
                say(f"{config}: {_outcome(rows[-1])}")
        finally:
            if shared is not None:
                shared.worker.close()
        return self.write_table(rows)


def _shared_env(devices) -> dict | None:
    if not devices:
        return None
    return {"CUDA_VISIBLE_DEVICES": str(devices[0]), "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}


class _KeepOpen:
    """The sandboxed worker shared by the configurations' runs: their ``close`` leaves it
    running for the next one (the ablation closes it at the end)."""

    def __init__(self, worker):
        self.worker = worker

    def run(self, *args, **kwargs):
        return self.worker.run(*args, **kwargs)

    def start(self):
        self.worker.start()

    def close(self):
        pass


def _outcome(row: dict) -> str:
    if row["best_id"] is None:
        return "no candidate trained successfully"
    if row["mean"] is None:
        return f"re-training failed: {row['error']}"
    return f"re-trained success {row['mean']:.3f} ± {row['std']:.3f}"


def markdown(data: dict) -> str:
    lines = [f"# Ablation: {data['task']}, mutator {data['mutator']}",
             "",
             f"{data['iterations']} iterations per evolving configuration ({data['iid_n']} "
             f"i.i.d. samples); each configuration's best re-trained on "
             f"{data['retrain_seeds']} fresh seeds (key {data['retrain_seed']}), "
             f"{data['budget']['full_steps']:,} steps per seed.",
             "",
             "| configuration | best | success in its run | re-trained mean ± std | per seed |",
             "|---|---|---|---|---|"]
    for r in data["rows"]:
        run_best = "-" if r["run_best"] is None else f"{r['run_best']:.3f}"
        mean = "-" if r["mean"] is None else f"{r['mean']:.3f} ± {r['std']:.3f}"
        if r.get("error"):
            mean = f"failed: {r['error']}"
        seeds = " ".join(f"{x:.2f}" for x in r["per_seed"])
        lines.append(f"| {r['config']} | {r['best_id'] or '-'} | {run_best} | {mean} | {seeds} |")
    return "\n".join(lines) + "\n"
