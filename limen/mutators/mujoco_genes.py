"""Observation features and reward terms for MuJoCo tasks, from the task's own hints.

The library is generic: every feature and term is an expression the task file
states in its ``offline`` dict, so a new MuJoCo task brings its knowledge with it.

    offline = {
        "features": {name: (size, "expression over state")},
        "terms": {name: (start weight, "expression over state, action, next_state")
                        or (start weight, {"potential": "expression over s"})},
        "default": {"obs": [names], "reward": {name: weight}},  # the task's default
        "helpers": "module-level source the expressions may call",  # optional
        "gamma": 0.97,  # discount of potential terms (optional, 1.0)
    }

A potential term pays ``gamma * P(next_state) - P(state)``: progress that summed
over a loop of states pays nothing, so it cannot be farmed by moving back and forth.
φ reads one state, so a feature over history is possible only where the state
carries it (a previous action, a running sum).
"""

from __future__ import annotations

import json


def _table(hints: dict, key: str) -> dict:
    table = hints.get(key)
    if not isinstance(table, dict) or not table:
        raise ValueError(f"the task's offline hints need a non-empty {key!r} dict "
                         "(see limen/mutators/mujoco_genes.py)")
    return table


def feature_names(hints: dict) -> list[str]:
    return list(_table(hints, "features"))


def reward_terms(hints: dict) -> dict[str, float]:
    """Term -> weight a newly added term starts with."""
    return {name: float(spec[0]) for name, spec in _table(hints, "terms").items()}


def default_genome(hints: dict) -> dict:
    """The task's default interface as a genome, as its hints state it."""
    default = hints.get("default") or {}
    genome = {"obs": list(default.get("obs", [])), "reward": dict(default.get("reward", {}))}
    if not genome["obs"] or not genome["reward"]:
        raise ValueError("the task's offline hints need 'default': {'obs': [...], 'reward': {...}}")
    _known(genome, hints)
    return genome


def obs_size(genome: dict, hints: dict) -> int:
    """Values φ returns for this genome, from the sizes the hints declare."""
    return sum(int(_table(hints, "features")[f][0]) for f in genome["obs"])


def _known(genome: dict, hints: dict) -> None:
    features, terms = _table(hints, "features"), _table(hints, "terms")
    unknown = [f for f in genome["obs"] if f not in features]
    unknown += [t for t in genome["reward"] if t not in terms]
    if unknown:
        raise ValueError(f"the genome names {unknown}, which this task's offline hints do not "
                         "define (was the task file changed?)")


def _potential(spec) -> str | None:
    return spec.get("potential") if isinstance(spec, dict) else None


def render(genome: dict, hints: dict) -> str:
    _known(genome, hints)
    features, terms = hints["features"], hints["terms"]
    helpers = (hints.get("helpers") or "").strip()
    potentials = []
    rew_lines = []
    for name, w in genome["reward"].items():
        expr = terms[name][1]
        if _potential(expr) is not None:
            fn = f"potential_{name}"
            potentials.append(f"def {fn}(s):\n    return {_potential(expr)}\n")
            expr = f"GAMMA * {fn}(next_state) - {fn}(state)"
        rew_lines.append(f"    reward = reward + {float(w)!r} * ({expr})  # {name}")
    obs_lines = [f"        jnp.ravel({features[f][1]}),  # {f}" for f in genome["obs"]]
    summary = json.dumps(genome, sort_keys=True)
    blocks = [f"# Written by LIMEN's offline mutator from the genome {summary}\n"
              "import jax\nimport jax.numpy as jnp\n",
              f"GAMMA = {float(hints.get('gamma', 1.0))!r}  # discount of potential terms\n"]
    blocks += [helpers + "\n"] if helpers else []
    blocks += potentials
    blocks.append("def get_observation(state):\n    parts = [\n" + "\n".join(obs_lines)
                  + "\n    ]\n    return jnp.concatenate([jnp.asarray(p, jnp.float32) "
                  "for p in parts])\n")
    blocks.append("def compute_reward(state, action, next_state):\n"
                  "    reward = jnp.float32(0.0)\n" + "\n".join(rew_lines)
                  + "\n    return jnp.asarray(reward, jnp.float32)\n")
    return "\n\n".join(blocks)


def render_library(hints: dict) -> str:
    """Every feature and every term of the library as one program (limen/genomes/):
    ``library_features()`` gives one function per feature, ``f(state)``, the feature as
    ``get_observation`` casts it, and ``library_terms()`` one per term,
    ``t(state, action, next_state, w)``, the term as ``compute_reward`` adds it at weight
    ``w``; both in library order. Apart, so a genome computes only its own genes."""
    features, terms = _table(hints, "features"), _table(hints, "terms")
    helpers = (hints.get("helpers") or "").strip()
    blocks = ["# LIMEN's offline library: every feature and term, weights as data\n"
              "import jax\nimport jax.numpy as jnp\n",
              f"GAMMA = {float(hints.get('gamma', 1.0))!r}  # discount of potential terms\n"]
    blocks += [helpers + "\n"] if helpers else []
    for i, (name, spec) in enumerate(features.items()):
        blocks.append(f"def feature_{i}(state):  # {name}\n"
                      f"    return jnp.asarray(jnp.ravel({spec[1]}), jnp.float32)\n")
    for j, (name, spec) in enumerate(terms.items()):
        expr = spec[1]
        if _potential(expr) is not None:
            fn = f"potential_{name}"
            blocks.append(f"def {fn}(s):\n    return {_potential(expr)}\n")
            expr = f"GAMMA * {fn}(next_state) - {fn}(state)"
        blocks.append(f"def term_{j}(state, action, next_state, w):  # {name}\n"
                      f"    return w * ({expr})\n")
    blocks.append("def library_features():\n    return ("
                  + "".join(f"feature_{i}, " for i in range(len(features))) + ")\n")
    blocks.append("def library_terms():\n    return ("
                  + "".join(f"term_{j}, " for j in range(len(terms))) + ")\n")
    return "\n\n".join(blocks)
