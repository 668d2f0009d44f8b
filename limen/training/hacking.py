"""The reward-hacking check: success that peaked and collapsed while the return rose.

A curve (eval success and training return per checkpoint) *collapsed* when some
checkpoint's success is at least ``DROP`` above the final checkpoint's, and the
training return at the final checkpoint is above the return at that checkpoint (by
more than ``RISE`` of the larger magnitude, so float noise is not a rise). The policy
then kept earning more of its reward while succeeding less: the reward can be earned
without the task. A record is flagged when the mean-over-seeds curve or any one
seed's curve collapsed. Only full-budget records are checked: a cascade-stopped
candidate never had the time to peak.
"""

from __future__ import annotations

from limen.core.results import EvalResult

DROP = 0.3
RISE = 0.05
_EPS = 1e-9  # success values are fractions of episodes: compare with a little slack


def collapse(success: list[float], returns: list[float], steps: list[int],
             drop: float = DROP) -> dict | None:
    """The evidence that one curve collapsed (its highest qualifying peak), or None."""
    if len(success) < 2:
        return None
    final, final_return = success[-1], returns[-1]
    best = None
    for i in range(len(success) - 1):
        fell = success[i] - final >= drop - _EPS
        rose = final_return - returns[i] > RISE * max(abs(returns[i]), abs(final_return), 1e-6)
        if fell and rose and (best is None or success[i] > success[best]):
            best = i
    if best is None:
        return None
    return {"peak": success[best], "peak_steps": steps[best], "final": final,
            "final_steps": steps[-1], "return_at_peak": returns[best],
            "final_return": final_return}


def _mean(xs) -> float:
    xs = xs if isinstance(xs, (list, tuple)) else [xs]
    return sum(xs) / max(len(xs), 1)


def _seed_values(values, n: int) -> list[float]:
    return list(values) if isinstance(values, (list, tuple)) else [values] * n


def hacking_check(curves: list[dict], drop: float = DROP) -> dict:
    """Check a record's ``curves`` (per checkpoint: ``eval_success`` and ``train_return``
    per seed, ``steps``): the mean curve's evidence, each collapsed seed's, the flag."""
    steps = [c.get("steps", i + 1) for i, c in enumerate(curves)]
    mean = collapse([_mean(c["eval_success"]) for c in curves],
                    [_mean(c["train_return"]) for c in curves], steps, drop)
    n = max((len(c["eval_success"]) for c in curves
             if isinstance(c["eval_success"], (list, tuple))), default=1)
    seeds = []
    for s in range(n if curves else 0):
        ev = collapse([_seed_values(c["eval_success"], n)[s] for c in curves],
                      [_seed_values(c["train_return"], n)[s] for c in curves], steps, drop)
        if ev is not None:
            seeds.append({"seed": s, **ev})
    return {"collapsed": mean is not None or bool(seeds), "drop": drop, "mean": mean,
            "seeds": seeds}


def annotate(record):
    """Store the check in a full-budget result (an EvalResult's ``hacking``) or record
    (a candidates.jsonl line's ``"hacking"``); returns it."""
    if isinstance(record, EvalResult):
        if record.ok and record.stage == "full" and record.curves:
            record.hacking = hacking_check(record.curves)
        return record
    if record.get("ok") and record.get("stage") == "full" and record.get("curves"):
        record["hacking"] = hacking_check(record["curves"])
    return record


def describe(check: dict | None) -> str:
    """One line for people and prompts; empty when nothing collapsed."""
    if not check or not check.get("collapsed"):
        return ""
    ev = check["mean"] or check["seeds"][0]
    who = "mean success" if check["mean"] else f"seed {ev['seed']}'s success"
    text = (f"{who} peaked at {ev['peak']:.2f} ({ev['peak_steps']:,} steps) and fell to "
            f"{ev['final']:.2f} ({ev['final_steps']:,}) while the training return rose "
            f"{ev['return_at_peak']:.3g} -> {ev['final_return']:.3g}")
    if check["seeds"]:
        text += f"; collapsed seeds: {', '.join(str(s['seed']) for s in check['seeds'])}"
    return text
