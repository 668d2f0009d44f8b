"""One candidate's evaluation result, typed: what ``evaluate_interface`` fills stage by
stage, a worker sends back as JSON, ``Evolution.tell`` reads by attribute, and a
candidate's line in candidates.jsonl holds (beside its id, parent and code).

``to_json`` writes the fields the result has (an unset optional field is left out, as
before this class) and ``from_json`` reads any such dict: keys it does not name are kept
in ``extra`` and written back, so an older or newer line loads and saves unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

# Written even when None: a trained result says "no error", "no dimension yet" outright.
ALWAYS = ("ok", "stage", "error", "obs_dim", "reward_nodes")


@dataclass
class EvalResult:
    ok: bool = False
    stage: str = "check"  # where it ended: a check stage, cascade, full, sandbox, mutate
    error: str | None = None
    failure: str | None = None  # rejected | error | timeout | memory | crash | mutator ...
    trace: str | None = None  # the traceback's tail, for an error
    obs_dim: int | None = None
    reward_nodes: int | None = None
    fitness: float | None = None  # mean success over the seeds (the task's metric)
    per_seed: list | None = None
    steps_per_seed: int | None = None
    passed_cascade: bool | None = None
    curves: list | None = None  # one point per chunk: steps, per-seed success, ...
    notes: list | None = None
    timings: dict | None = None  # check_s, compile_s, run_s, total_s, warmup_s ...
    policy: str | None = None  # the best seed's bundle, where one was kept
    resumed: dict | None = None  # taken up from a checkpoint: from which chunk
    continued: dict | None = None  # --fitness robust: the 2x training in the same job
    hacking: dict | None = None  # limen.training.hacking's check of the success curve
    batched: dict | None = None  # trained as a genome in a batch (limen/genomes/)
    transfer: dict | None = None  # limen eval --transfer: the native rollouts
    at_budget: dict | None = None  # limen eval --longer: read back at the 1x budget
    # --fitness robust: fitness is the lower of the final one and the 2x-budget one
    fitness_final: float | None = None
    fitness_2x: float | None = None
    per_seed_2x: list | None = None
    steps_2x: int | None = None
    hacking_2x: dict | None = None
    curves_2x: list | None = None
    extra: dict = field(default_factory=dict)  # keys this class does not name

    @classmethod
    def fresh(cls) -> "EvalResult":
        """Where ``evaluate_interface`` starts: nothing trained, every list empty."""
        return cls(fitness=0.0, per_seed=[], curves=[], notes=[], timings={})

    @classmethod
    def failed(cls, stage: str, error: str, failure: str, **more) -> "EvalResult":
        return cls(ok=False, stage=stage, error=error, failure=failure, **more)

    def to_json(self) -> dict:
        out = {}
        # --fitness robust says "no 2x run" outright: fitness_2x null beside fitness_final
        always = ALWAYS + (("fitness_2x",) if self.fitness_final is not None else ())
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "extra" and (value is not None or f.name in always):
                out[f.name] = value
        return {**out, **self.extra}

    @classmethod
    def from_json(cls, data: dict) -> "EvalResult":
        known = {f.name for f in fields(cls)} - {"extra"}
        return cls(**{k: v for k, v in data.items() if k in known},
                   extra={k: v for k, v in data.items() if k not in known})

    def note(self, text: str) -> None:
        self.notes = [*(self.notes or []), text]

    def time(self, name: str, seconds: float) -> None:
        self.timings = {**(self.timings or {}), name: seconds}
