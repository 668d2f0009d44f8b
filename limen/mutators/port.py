"""Another run's best interfaces carried into this run (``limen evolve --seed-from RUN``).

The use it is made for: evolve on the simulator's truth first (sim mode: cheap, and the
paper's setting), then start a robot-mode run from what that found, so the search on the
sensors begins where the one on the truth ended. An offline genome is carried gene by
gene: each φ feature through the task's ``offline["robot_port"]`` table (sim feature ->
the robot feature that measures it, None where the robot cannot: the push, the true
height), its reward as it is, since R reads the whole state in both modes. Any other
program (an LLM's) comes over as written: if it reads a field the robot has no sensor
for, the robot-mode check refuses it, naming the field, and that is a recorded failure.
"""

from __future__ import annotations

import copy

from limen.core.record import is_elite
from limen.core.store import RunStore
from limen.mutators.base import MutationError, Proposal
from limen.core.interface import Interface


def source_elites(run_dir: str, task_name: str, n: int) -> tuple[str, list[dict]]:
    """The observe mode of the run in ``run_dir`` and its ``n`` best trained candidates,
    best first (the earliest on a tie)."""
    store = RunStore(run_dir)
    if not store.exists():
        raise ValueError(f"--seed-from {run_dir}: no run there (no run.json)")
    saved = store.settings()
    if saved.get("task") != task_name:
        raise ValueError(f"--seed-from {run_dir} is a run of task {saved.get('task')!r}, "
                         f"not {task_name!r}")
    elites = sorted((r for r in store.load() if is_elite(r)),
                    key=lambda r: (-r["fitness"], r["iteration"]))
    return saved.get("observe", "sim"), elites[:n]


def port_genome(genome: dict, table: dict) -> tuple[dict, list[str], list[str]]:
    """``genome`` with its φ features through ``table``: (ported genome, "a->b" renames,
    features dropped). A feature the table does not name is dropped too."""
    out = copy.deepcopy(genome)
    obs, renamed, dropped = [], [], []
    for f in genome["obs"]:
        to = table.get(f)
        if to is None:
            dropped.append(f)
            continue
        if to != f:
            renamed.append(f"{f}->{to}")
        if to not in obs:
            obs.append(to)
    out["obs"] = obs
    return out, renamed, dropped


def unknown_targets(table: dict, features: dict) -> list[str]:
    """The robot features ``table`` names that ``features`` (robot mode's) lacks."""
    return sorted({v for v in table.values() if v is not None} - set(features))


def port(task, record: dict, source_run: str, source_observe: str) -> Proposal:
    """``record`` of the run ``source_run`` (observed ``source_observe``) as a proposal for
    ``task`` (loaded in this run's observe mode)."""
    from limen.mutators.offline import LIBRARIES

    label = f"{record['id']} of {source_run} ({source_observe} mode, {record['fitness']:.3f})"
    meta = {"ported_from": {"run": str(source_run), "id": record["id"],
                            "observe": source_observe, "fitness": record["fitness"]}}
    target = task.observe
    genome = (record.get("meta") or {}).get("genome")
    if source_observe == target or not genome or task.family not in LIBRARIES:
        why = "" if source_observe == target else "; its φ as written (no genome to carry)"
        if genome:  # the offline mutator goes on from it
            meta["genome"] = genome
        return Proposal(Interface(record["observation"], record["reward"]),
                        f"seeded from {label}{why}", meta)
    if source_observe != "sim" or target != "robot":
        raise MutationError(f"cannot carry a {source_observe}-mode genome into {target} mode")
    table = task.offline.get("robot_port")
    if not table:
        raise MutationError(f"task {task.name} declares no offline['robot_port'] table: "
                            "its sim-mode genomes cannot be carried to the robot")
    if unknown := unknown_targets(table, task.offline["features"]):
        raise MutationError(f"task {task.name}'s offline['robot_port'] names {unknown}, which "
                            "are no robot-mode feature (a sensor or offline['robot_features'])")
    ported, renamed, dropped = port_genome(genome, table)
    if not ported["obs"]:
        raise MutationError(f"no feature of {record['id']}'s φ reads on the robot "
                            f"(dropped: {', '.join(dropped)})")
    lib = LIBRARIES[task.family]
    source = lib.render(ported, task.offline)
    note = (f"seeded from {label}, its φ on the sensors: "
            + ", ".join(renamed or ["no renames"])
            + (f"; dropped {', '.join(dropped)}" if dropped else ""))
    return Proposal(Interface(source, source), note, {**meta, "genome": ported})
