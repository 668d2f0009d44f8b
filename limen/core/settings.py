"""A run's settings: what ``limen evolve`` (and the ROS evolve node) was asked to do,
stored in the run's run.json and read back when it resumes."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from limen.core.mode import check_mode
from limen.core.store import RunStore

EVOLVE_MODES = ("joint", "reward", "obs")
FITNESSES = ("final", "robust")


@dataclass
class Settings:
    task: str = "gridworld-easy"
    mutator: str = "offline"
    iterations: int = 10
    seed: int = 0
    budget: dict = field(default_factory=dict)  # overrides of the task's Budget fields
    ppo: dict = field(default_factory=dict)  # overrides of PPOConfig fields
    seconds: float = 900.0  # per candidate, wall clock
    memory_mb: int = 8192  # per candidate, resident
    top_k: int = 3
    diverse_n: int = 2
    failures_n: int = 2
    evolve: str = "joint"  # joint | reward (φ fixed to the default) | obs (R fixed)
    iid: bool = False  # every mutation starts from the default with no feedback
    max_cost: float | None = None  # USD over the whole run, LLM mutators
    max_mutator_failures: int = 3  # consecutive failed mutations before stopping
    llm: dict = field(default_factory=dict)  # ClientSettings fields: model, base_url, ...
    prompts: str | None = None  # directory overriding limen/prompts/*.md
    prices: str | None = None  # price table overriding limen/mutators/prices.toml
    replay: str | None = None  # run directory whose replies the replay mutator uses
    workers: int = 1  # candidates evaluated at once (CPU workers)
    devices: list = field(default_factory=list)  # GPU ids: workers pinned to each
    workers_per_device: int | None = None  # workers sharing each GPU (None: the task's own)
    save_policies: bool = False  # keep each trained candidate's best policy in policies/<id>/
    fitness: str = "final"  # final (the paper's) | robust (min of final and 2x-budget success)
    observe: str = "sim"  # sim (the paper's: φ reads the simulator) | robot (its sensors only)
    batch: int = 0  # >0: offline genomes train this many at a time as data (limen/genomes/)
    seed_from: str | None = None  # a run whose best candidates open this one (mutators/port.py)
    seed_n: int = 3  # how many of them: iterations 1..seed_n

    def __post_init__(self):
        """The checks that need no task: a bad setting fails where it is made (the CLI,
        the ROS node, a resumed run.json), before anything runs."""
        if self.evolve not in EVOLVE_MODES:
            raise ValueError(f"unknown evolve mode {self.evolve!r}: joint, reward or obs")
        if self.fitness not in FITNESSES:
            raise ValueError(f"unknown fitness {self.fitness!r}: final or robust")
        check_mode(self.observe)
        if not isinstance(self.batch, int) or self.batch < 0:
            raise ValueError(f"batch must be a whole number of genomes, not {self.batch!r}")
        if not isinstance(self.seed_n, int) or self.seed_n < 1:
            raise ValueError(f"seed_n must be 1 or more candidates, not {self.seed_n!r}")
        if self.batch and (why := self.batch_refusal()):
            raise ValueError(why)

    def batch_refusal(self) -> str | None:
        """Why ``--batch`` cannot run with these settings, if so."""
        if self.fitness != "final":
            return "--batch trains each genome once: it cannot be combined with --fitness robust"
        if self.save_policies:
            return "--batch does not save policies yet: drop --save-policies or --batch"
        if self.devices and len(self.devices) > 1:
            return "--batch runs one batch on one device: give one --devices id"
        return None

    @classmethod
    def of_run(cls, store: RunStore, **changes) -> "Settings":
        """The settings a run was started with (its run.json, less the time it was made),
        with ``changes`` on top."""
        saved = {k: v for k, v in store.settings().items() if k != "created"}
        return cls(**{**saved, **changes})

    @classmethod
    def start(cls, given: dict) -> "Settings":
        """New settings from ``given`` (field -> value; None: the field's default), the one
        constructor the CLI's ``evolve`` and ``ablate`` and the ROS evolve node share."""
        if unknown := set(given) - {f.name for f in fields(cls)}:
            raise ValueError(f"not a setting: {', '.join(sorted(unknown))}")
        return cls(**{k: v for k, v in given.items() if v is not None})

    @classmethod
    def resume(cls, store: RunStore, given: dict) -> "Settings":
        """A stored run's settings with what may change between sessions taken from
        ``given`` (field -> value; None: not given): the one rule the CLI, ``limen
        ablate`` and the ROS evolve node share. Where it runs and for how long may change;
        its trainer and observe mode may not (ValueError); other fields keep the run's."""
        s = cls.of_run(store)
        for name in RESUMABLE:
            if given.get(name) is not None:
                setattr(s, name, given[name])
        if given.get("save_policies"):  # from here on; earlier policies are not kept
            s.save_policies = True
        ppo = given.get("ppo")  # PPO overrides, a preset's resolved (training/config.py)
        if ppo is not None and (ppo.get("preset") or ppo) != (s.ppo.get("preset") or s.ppo):
            raise ValueError(f"--ppo {ppo.get('preset', 'ours')}: a resumed run keeps the "
                             f"trainer it started with ({s.ppo.get('preset', 'ours')})")
        if given.get("observe") is not None and given["observe"] != s.observe:
            raise ValueError(f"--observe {given['observe']}: a resumed run keeps its mode "
                             f"({s.observe})")
        s.__post_init__()  # a changed --batch or --devices is checked as a new one is
        return s

    def budget_on(self, task):
        """The task's Budget with this run's overrides."""
        return task.budget._replace(**self.budget)

    def validate(self, task) -> None:
        """The check that needs the task: its budget's cascade gate must be readable."""
        if why := self.budget_on(task).gate_error(task):
            raise ValueError(why)


# What a resumed run may change (where it runs, how long, what it keeps):
RESUMABLE = ("iterations", "max_cost", "devices", "workers", "workers_per_device", "batch")
ROBUST_FACTOR = 2  # --fitness robust trains an archive entrant this many times as long
