"""The offline mutator's hints, checked on real states: every feature and term the task's
gene library can render, the hints' default genome against the default interface, and
``gamma`` against the PPO discount.

Each feature is rendered alone into a φ and checked with a reward that cannot fail, each
term alone into an R with such a φ, so a broken hint is a finding naming that hint and
that field, never an exception and never another hint's fault. The features (and the
terms) are compiled together, in one graph, and each judged on its own values; a joint
compile that fails falls back to one compile each (``run_checks_together``).
"""

from __future__ import annotations

import json
import math
import re

from limen.task_tools.check_programs import (ZERO_OBSERVATION, ZERO_REWARD, checked,
                                            checked_many, difference, values)
from limen.mutators.offline import LIBRARIES
from limen.core.interface import Interface


def check_hints(report, task, transitions, default) -> None:
    """Add the features, terms, genome and gamma findings. ``default`` is the task's default
    interface, checked (or None where it failed)."""
    if not task.offline:
        for section in ("features", "terms", "genome"):
            report.add(section, "offline", "hints", "skip",
                       "the task gives no offline hints: only LLM mutators can evolve it")
        check_gamma(report, task)
        return
    library = LIBRARIES.get(task.family)
    if library is None:
        report.add("features", "family", "family", "fail",
                   f"family {task.family!r} has no gene library; the offline mutator knows "
                   f"{', '.join(repr(k) for k in LIBRARIES)} (hints need family=\"mujoco\")")
        return
    if transitions is None:
        for section in ("features", "terms", "genome"):
            report.add(section, "offline", "hints", "skip", "no sampled states to run them on")
    else:
        check_features(report, task, library, transitions)
        check_terms(report, task, library, transitions)
        check_default_genome(report, task, library, transitions, default)
    check_gamma(report, task, library)


def _names(report, section: str, lister, hints) -> list:
    try:
        return list(lister(hints))
    except Exception as e:  # hints missing a table the library needs
        report.add(section, section, "hints", "fail", f"{type(e).__name__}: {e}")
        return []


def _render(library, genome: dict, hints: dict):
    """(source, None), or (None, why) where the library cannot render the genome."""
    try:
        return library.render(genome, hints), None
    except Exception as e:
        return None, f"rendering failed: {type(e).__name__}: {e}"


class _BadField(ValueError):
    """A malformed part of one hint: ``field`` names it."""

    def __init__(self, field: str, why: str):
        super().__init__(why)
        self.field = field


def _declared(hints: dict, table: str, name: str):
    """The hint's own (first, second) entry, or None where the library defines it itself."""
    spec = (hints.get(table) or {}).get(name)
    if spec is None:
        return None
    if not isinstance(spec, (tuple, list)) or len(spec) != 2:
        raise ValueError(f"is {spec!r}; write ({'size' if table == 'features' else 'weight'}, "
                         "expression)")
    return spec


# ---------------------------------------------------------------- features


def check_features(report, task, library, transitions) -> None:
    hints = task.offline
    _check_helpers(report, task, library, transitions)
    names = _names(report, "features", library.feature_names, hints)
    plans = [_feature_plan(library, hints, name) for name in names]
    results = checked_many([None if src is None else Interface(src, ZERO_REWARD)
                            for _, src, _ in plans], task, transitions)
    for name, (size, _, failure), (program, why) in zip(names, plans, results):
        if failure is not None:
            report.add("features", name, *failure)
        elif program is None:
            report.add("features", name, "expression", "fail", why)
        elif size is not None and program.obs_dim != size:
            report.add("features", name, "size", "fail",
                       f"declared {size} values, renders {program.obs_dim} on real states")
        else:
            report.add("features", name, "expression", "ok", f"{program.obs_dim} values")
            _notes(report, "features", name, program)


def _check_helpers(report, task, library, transitions) -> None:
    # Helpers load with every rendered program: broken, they break every hint.
    if not task.offline.get("helpers"):
        return
    source, why = _render(library, {"obs": [], "reward": {}}, task.offline)
    if source is not None:
        _, why = checked(Interface(ZERO_OBSERVATION, source), task, transitions)
    if why:
        report.add("features", "helpers", "helpers", "fail", why)


def _feature_plan(library, hints, name: str):
    """(declared size or None, rendered source or None, None or the failure to report as
    (field, "fail", why))."""
    try:
        spec = _declared(hints, "features", name)
        size = None if spec is None else spec[0]
        if spec is not None and (not isinstance(size, int) or isinstance(size, bool)
                                 or size < 1):
            raise _BadField("size", f"{size!r}: declare a whole number of values >= 1")
    except ValueError as e:  # _BadField, or a spec that is no (size, expression) pair
        return None, None, (getattr(e, "field", "spec"), "fail", str(e))
    source, why = _render(library, {"obs": [name], "reward": {}}, hints)
    return size, source, None if source is not None else ("expression", "fail", why)


def _notes(report, section: str, name: str, program) -> None:
    for note in program.notes:
        report.add(section, name, "expression", "note", note)


# ---------------------------------------------------------------- terms


def check_terms(report, task, library, transitions) -> None:
    terms = _term_names(report, task.offline, library)
    plans = [_term_plan(library, task.offline, name, weight) for name, weight in terms.items()]
    results = checked_many([None if src is None else Interface(ZERO_OBSERVATION, src)
                            for _, _, src, _ in plans], task, transitions)
    for name, (weight, field, _, failure), (program, why) in zip(terms, plans, results):
        if failure is not None:
            report.add("terms", name, *failure)
        elif program is None:
            report.add("terms", name, field, "fail", why)
        else:
            report.add("terms", name, field, "ok", f"weight {weight:g}")
            _notes(report, "terms", name, program)


def _term_names(report, hints, library) -> dict:
    """Term -> starting weight. Where the library refuses the whole table (one bad weight
    does), the declared names, so each term is still checked and the bad one named."""
    try:
        return dict(library.reward_terms(hints))
    except Exception as e:
        declared = hints.get("terms")
        if isinstance(declared, dict) and declared:
            return {name: None for name in declared}
        report.add("terms", "terms", "hints", "fail", f"{type(e).__name__}: {e}")
        return {}


def _term_spec(hints: dict, name: str, weight):
    """(weight, which field the expression is) from the hint's own spec; _BadField
    where a part of it is malformed."""
    spec = _declared(hints, "terms", name)
    if spec is None:
        return weight, "expression"
    w, expr = spec
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
        raise _BadField("weight", f"{w!r}: a finite number (the weight a new term starts with)")
    if isinstance(expr, dict):
        if not isinstance(expr.get("potential"), str):
            raise _BadField("potential", f"{expr!r}: write {{'potential': 'expression over s'}}")
        return float(w), "potential"
    if not isinstance(expr, str):
        raise _BadField("expression", f"{expr!r}: an expression over state, action, next_state")
    return float(w), "expression"


def _term_plan(library, hints, name: str, weight):
    """(weight, field, rendered source or None, None or the failure as (field, "fail",
    why))."""
    try:
        weight, field = _term_spec(hints, name, weight)
    except ValueError as e:  # _BadField, or a spec that is no (weight, expression) pair
        return weight, None, None, (getattr(e, "field", "spec"), "fail", str(e))
    source, why = _render(library, {"obs": [], "reward": {name: weight}}, hints)
    return weight, field, source, None if source is not None else (field, "fail", why)


# ---------------------------------------------------------------- default genome


def check_default_genome(report, task, library, transitions, default) -> None:
    """The genome the offline mutator starts from must be the task's default interface:
    the same φ and R values on the sampled states (a hand-copied ``default`` drifts)."""
    own = "default" in task.offline  # else the library fixes it: the task cannot change it
    try:
        genome = library.default_genome(task.offline)
    except Exception as e:
        report.add("genome", "default", "default", "fail", f"{type(e).__name__}: {e}")
        return
    source, why = _render(library, genome, task.offline)
    program = None
    if source is not None:
        program, why = checked(Interface.from_text(source), task, transitions)
    if program is None:
        report.add("genome", "default", "default", "fail", why)
        return
    if default is None:
        report.add("genome", "default", "default", "skip", "the default interface failed")
        return
    ours, theirs = values(program, transitions), values(default, transitions)
    for i, part in enumerate(("obs", "reward")):
        gap = difference(ours[i], theirs[i])
        if gap is None:
            report.add("genome", "default", part, "ok", f"{part} matches the default interface")
        elif own:
            report.add("genome", "default", part, "fail", f"{part}: {gap}")
        else:
            report.add("genome", "default", part, "note",
                       f"{part}: the {task.family} library starts from its own genome "
                       f"{json.dumps(genome, sort_keys=True)}, not the task's default: {gap}")


# ---------------------------------------------------------------- gamma

_GAMMA_LINE = re.compile(r"^GAMMA = (\S+)", re.MULTILINE)  # as both libraries write it


def _discounts(library, hints: dict) -> dict:
    """Term -> the discount its rendered program applies, for the terms that are
    potential differences (``GAMMA * P(s') - P(s)``, in either library)."""
    found = {}
    for name, weight in _quiet_terms(library, hints).items():
        source, _ = _render(library, {"obs": [], "reward": {name: weight}}, hints)
        line = _GAMMA_LINE.search(source or "")
        if source and "GAMMA *" in source and line:
            found[name] = float(line.group(1))
        # (a term that does not render is the terms check's finding, not this one's)
    return found


def _quiet_terms(library, hints: dict) -> dict:
    try:
        return dict(library.reward_terms(hints))
    except Exception:  # one bad weight: the declared names still render (any weight will do)
        return {name: 1.0 for name in hints.get("terms") or {}}


def check_gamma(report, task, library=None) -> None:
    """Potential terms must discount as PPO does (the task's ``ppo``, else PPOConfig's):
    only then does the shaping leave the best policy alone."""
    from limen.training.config import config_for

    try:
        discount = config_for(task).gamma
    except ValueError as e:
        report.add("gamma", "gamma", "ppo", "fail", f"the task's ppo settings: {e}")
        return
    hints = task.offline or {}
    discounted = _discounts(library, hints) if library is not None else {}
    wrong = sorted(n for n, g in discounted.items() if g != discount)
    given = hints.get("gamma")
    if wrong:
        said = (f"hints {given!r}" if "gamma" in hints
                else "the library's default (no gamma in the hints)")
        report.add("gamma", "gamma", "gamma", "fail",
                   f"potential terms {', '.join(wrong)} discount with {discounted[wrong[0]]:g} "
                   f"({said}), PPO with {discount:g}: set \"gamma\": {discount:g} in the hints")
    elif "gamma" in hints and given != discount:
        report.add("gamma", "gamma", "gamma", "fail",
                   f"hints {given!r}, PPO discount {discount:g} (the task's ppo gamma): "
                   "make them equal")
    elif discounted:
        report.add("gamma", "gamma", "gamma", "ok", f"{discount:g} = PPO discount "
                   f"({len(discounted)} potential terms)")
        _preset_gammas(report, task, discount)
    else:
        report.add("gamma", "gamma", "gamma", "ok", "not used (no potential terms)")


def _preset_gammas(report, task, gamma: float) -> None:
    for name, preset in (task.presets or {}).items():
        other = (preset.get("ppo") or {}).get("gamma", gamma)
        if other != gamma:
            report.add("gamma", "gamma", f"presets.{name}", "note",
                       f"--ppo {name} trains with gamma {other:g}, the hints discount with "
                       f"{gamma:g}")
