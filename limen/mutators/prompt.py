"""The mutation prompt: task, parent with its scores and learning curve, top
performers, a diverse archive sample, and recent failures.

The wording lives in ``limen/prompts/*.md`` (``string.Template``, ``$name``
placeholders). A user's ``--prompts DIR`` overrides any of those files.
Placeholders: system.md: max_obs_dim, allowed_imports, constants; mutate.md:
task_name, task_description, state_doc, mode_instructions, parent_id, parent, top,
diverse, failures, answer_functions; mode_*.md and iid.md: task_name, mode.
"""

from __future__ import annotations

import string
from pathlib import Path

from limen.training.hacking import describe
from limen.safety.program import ALLOWED_IMPORTS, MAX_OBS_DIM

BUILTIN = Path(__file__).resolve().parent.parent / "prompts"
FILES = ("system.md", "mutate.md", "mode_joint.md", "mode_reward.md", "mode_obs.md", "iid.md")
MODES = ("joint", "reward", "obs")
TRACE_CHARS = 1200
CODE_LINES = 80


class Templates:
    def __init__(self, directory: str | Path | None = None):
        if directory and not Path(directory).is_dir():
            raise ValueError(f"prompt directory not found: {directory}")
        self.text = {}
        for name in FILES:
            user = Path(directory) / name if directory else None
            path = user if user and user.is_file() else BUILTIN / name
            self.text[name] = path.read_text()

    def fill(self, name: str, **values) -> str:
        return string.Template(self.text[name]).safe_substitute(values).strip()


def _trend(values: list[float]) -> str:
    if len(values) < 2:
        return "flat"
    first, last = values[0], values[-1]
    span = max(abs(first), abs(last), 1e-6)
    if abs(last - first) < 0.05 * span:
        return "flat"
    return "rising" if last > first else "falling"


def _mean(xs) -> float:
    xs = list(xs) if isinstance(xs, (list, tuple)) else [xs]
    return sum(xs) / max(len(xs), 1)


def scores(record: dict) -> str:
    """Final success, per-seed spread, curve shape and warnings, in a few lines."""
    if not record.get("ok"):
        return f"failed at stage {record.get('stage')}: {record.get('error')}"
    per_seed = record.get("per_seed") or []
    lines = [f"success {record['fitness']:.3f} (per seed "
             f"{', '.join(f'{s:.2f}' for s in per_seed)}; spread "
             f"{(max(per_seed) - min(per_seed)) if per_seed else 0:.2f}), "
             f"observation size {record.get('obs_dim')}, reward AST nodes "
             f"{record.get('reward_nodes')}"]
    curves = record.get("curves") or []
    if curves:
        steps = curves[-1].get("steps", 0)
        success = [_mean(c["eval_success"]) for c in curves]
        ret = [_mean(c["train_return"]) for c in curves]
        stopped = "" if record.get("passed_cascade", True) else \
            " (stopped by the cascade: too little success early on)"
        lines.append(f"trained {steps:,} steps per seed{stopped}; success by checkpoint: "
                     + " ".join(f"{s:.2f}" for s in success))
        if all("eval_error" in c for c in curves):  # moves while success is still 0
            lines.append("mean error by checkpoint (the task's distance from success, lower "
                         "is better): " + " ".join(f"{_mean(c['eval_error']):.3g}"
                                                   for c in curves))
        lines.append(f"episode return (your reward) {ret[0]:.3g} -> {ret[-1]:.3g}, "
                     f"{_trend(ret)}; policy entropy {_mean(curves[0]['entropy']):.2f} -> "
                     f"{_mean(curves[-1]['entropy']):.2f}")
        if success[-1] < 0.05 and ret[-1] > ret[0] and _trend(ret) == "rising":
            lines.append("warning: the return rises while success stays near zero, so the "
                         "reward can be earned without succeeding")
        hacked = describe(record.get("hacking"))
        if hacked:
            lines.append(f"warning: reward hacking: {hacked}. The policy learned to earn "
                         "this reward without solving the task; change the reward so that "
                         "it cannot be earned that way")
    if record.get("fitness_2x") is not None:
        lines.append(f"robust fitness: success {record['fitness_final']:.3f} at the budget, "
                     f"{record['fitness_2x']:.3f} when trained twice as long")
        hacked = describe(record.get("hacking_2x"))
        if hacked:
            lines.append(f"warning: reward hacking when trained twice as long: {hacked}")
    for note in record.get("notes") or []:
        lines.append(f"warning: {note}")
    return "\n".join(lines)


def _fence(code: str, max_lines: int | None = None) -> str:
    lines = code.strip("\n").splitlines()
    if max_lines and len(lines) > max_lines:
        lines = lines[:max_lines] + [f"# ... ({len(lines) - max_lines} more lines)"]
    return "```python\n" + "\n".join(lines) + "\n```"


def code_of(record: dict, max_lines: int | None = None) -> str:
    obs, rew = record.get("observation") or "", record.get("reward") or ""
    if obs == rew:
        return _fence(obs, max_lines)
    return _fence(obs, max_lines) + "\n\n" + _fence(rew, max_lines)


def candidate(record: dict, with_scores: bool = True, max_lines: int | None = None) -> str:
    head = f"### {record['id']}"
    if record.get("note"):
        head += f": {record['note']}"
    body = [head]
    if with_scores:
        body.append(scores(record))
    body.append(code_of(record, max_lines))
    return "\n\n".join(body)


def failure(record: dict) -> str:
    trace = (record.get("trace") or "").strip()
    text = [f"### {record['id']} failed at stage `{record.get('stage')}`",
            f"error: {record.get('error')}"]
    if trace:
        text.append("traceback (tail):\n```\n" + trace[-TRACE_CHARS:] + "\n```")
    if record.get("observation") or record.get("reward"):
        error = str(record.get("error"))
        shown = dict(record)  # show only the program the error names, when it names one
        if "compute_reward" in error and "get_observation" not in error:
            shown["observation"] = record.get("reward")
        elif "get_observation" in error and "compute_reward" not in error:
            shown["reward"] = record.get("observation")
        text.append("its code:\n" + code_of(shown, CODE_LINES))
    return "\n\n".join(text)


def build(ctx, templates: Templates, mode: str = "joint", iid: bool = False) -> tuple[str, str]:
    """(system, user) messages for one mutation."""
    if mode not in MODES:
        raise ValueError(f"unknown evolve mode {mode!r}; choose from {', '.join(MODES)}")
    task = ctx.task
    system = templates.fill(
        "system.md", max_obs_dim=MAX_OBS_DIM,
        allowed_imports=", ".join(f"`{m}`" for m in sorted(ALLOWED_IMPORTS)),
        constants=", ".join(f"`{k}`" for k in sorted(task.constants)) or "(none)")
    common = {"task_name": task.name, "mode": mode}
    instructions = templates.fill(f"mode_{mode}.md", **common)
    if iid:
        instructions = templates.fill("iid.md", **common) + "\n\n" + instructions
    answer = {"joint": "`get_observation` and/or `compute_reward`.",
              "reward": "`compute_reward`.", "obs": "`get_observation`."}[mode]
    none = "(none yet)"
    parent = candidate(ctx.parent, with_scores=not iid)
    top = [r for r in ctx.top if r["id"] != ctx.parent["id"]]
    user = templates.fill(
        "mutate.md", **common, task_description=task.description.strip(),
        state_doc=task.state_doc.strip(), mode_instructions=instructions,
        parent_id=ctx.parent["id"], parent=parent,
        top="\n\n".join(candidate(r, max_lines=CODE_LINES) for r in top) or none,
        diverse="\n\n".join(candidate(r, max_lines=CODE_LINES) for r in ctx.diverse) or none,
        failures="\n\n".join(failure(r) for r in ctx.failures) or none,
        answer_functions=answer)
    return system, user
