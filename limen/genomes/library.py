"""A task's gene library as one program, and a genome as data for it.

The offline mutator's genome names features (φ concatenates them) and weighted reward
terms (R sums them). Rendered to source, every genome is a program of its own and compiles
as one. Here the library's program computes every feature and every term once, and a
genome becomes :class:`Genes`, arrays the compiled trainer takes as input: which features,
in the genome's order, fill the front of φ's vector (the rest are zeros), and which terms,
in the genome's order, R adds with which weights. Both are the rendered program's values,
bit for bit, on the same state (``tests/test_genomes.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from limen.mutators import mujoco_genes, xland_genes
from limen.safety.program import Rejected, load_function

LIBRARIES = {"xland": xland_genes, "mujoco": mujoco_genes}  # by Task.family
# φ's width in the library trainer, where the library's features are more: its first layers
# cost in proportion (on the CPU, training is mostly the MLP). 192 holds a gridworld genome's
# widest view (seen7, 147 values) and a few features; a wider genome trains the ordinary way.
WIDTH = 192


class Genes(NamedTuple):
    """One genome as the trainer's input (one row per seed in a batch)."""

    obs_index: Any  # (width,) int32: positions in the library's φ of the genome's values,
    #                 in its order, then F (the zero after the library's F values)
    obs_dim: Any  # () int32: the genome's own φ size
    term_index: Any  # (T,) int32: the genome's terms in its order, then T (a zero)
    weights: Any  # (T,) float32: each library term's weight (0 where unused)
    features_on: Any  # (n_features,) bool: the library's features the genome uses
    terms_on: Any  # (T,) bool: the library's terms the genome uses
    active: Any  # () bool: whether this row trains (an empty batch slot does not)


@dataclass
class Library:
    """The compiled library of one task: features and terms, in library order."""

    family: Any  # the genes module (limen.mutators.xland_genes or mujoco_genes)
    hints: dict
    features: list[str]
    sizes: list[int]  # values each feature gives
    terms: list[str]
    source: str
    feature_fns: tuple  # one per feature: state -> 1-D float32 array
    term_fns: tuple  # one per term: (state, action, next_state, weight) -> scalar
    view: Callable  # what φ reads of a state (robot mode: the sensors)
    width: int = 0  # φ's size as the trainer sees it: the widest genome it takes

    def __post_init__(self):
        self.width = min(self.full_dim, self.width or WIDTH)

    @property
    def full_dim(self) -> int:
        return int(sum(self.sizes))

    def offsets(self) -> dict[str, tuple[int, int]]:
        ends = np.cumsum(self.sizes)
        return {f: (int(e - n), int(e)) for f, n, e in zip(self.features, self.sizes, ends)}

    def obs_dim(self, genome: dict) -> int:
        """Values the genome's φ gives (its rendered program's ``obs_dim``)."""
        at = self.offsets()
        return sum(at[f][1] - at[f][0] for f in genome["obs"] if f in at)

    def genes(self, genome: dict, active: bool = True) -> Genes:
        """``genome`` (the offline mutator's dict) as arrays; ValueError for a gene the
        library does not have, or a φ wider than the trainer's ``width``."""
        unknown = [f for f in genome["obs"] if f not in self.features]
        unknown += [t for t in genome["reward"] if t not in self.terms]
        if unknown:
            raise ValueError(f"the genome names {unknown}, which this task's library does not "
                             "have (was the task file changed?)")
        at = self.offsets()
        rows = [i for f in genome["obs"] for i in range(*at[f])]
        if len(rows) > self.width:
            raise ValueError(f"the genome's φ has {len(rows)} values, more than the "
                             f"{self.width} the library trainer takes")
        F, T = self.full_dim, len(self.terms)
        obs_index = np.full(self.width, F, np.int32)
        obs_index[:len(rows)] = rows
        term_index = np.full(T, T, np.int32)
        term_index[:len(genome["reward"])] = [self.terms.index(t) for t in genome["reward"]]
        weights = np.zeros(T, np.float32)
        for t, w in genome["reward"].items():
            weights[self.terms.index(t)] = np.float32(w)
        features_on = np.array([f in genome["obs"] for f in self.features])
        terms_on = np.array([t in genome["reward"] for t in self.terms])
        return Genes(obs_index, np.int32(len(rows)), term_index, weights, features_on, terms_on,
                     np.bool_(active))

    def phi(self, state, genes: Genes):
        """The genome's φ at the front of a vector of ``width`` values, zeros after.
        Each feature is computed only where the genome uses it, when its genes are one
        genome's (seeds mapped, as on the CPU); batched genes compute all and pick."""
        seen = self.view(state)
        parts = [_where_on(on, fn, n, seen)
                 for on, fn, n in zip(genes.features_on, self.feature_fns, self.sizes)]
        full = jnp.concatenate(parts + [jnp.zeros(1, jnp.float32)])
        return full[genes.obs_index]

    def reward(self, state, action, next_state, genes: Genes):
        """The genome's R: its terms added in its order, as the rendered program adds them."""
        terms = [jax.lax.cond(on, lambda fn=fn, w=w: _scalar(fn(state, action, next_state, w)),
                              lambda: jnp.float32(0.0))
                 for on, fn, w in zip(genes.terms_on, self.term_fns, genes.weights)]
        padded = jnp.stack(terms + [jnp.float32(0.0)])
        reward = jnp.float32(0.0)
        for k in range(len(terms)):  # x + 0.0 is x: the padding changes no bit
            reward = reward + padded[genes.term_index[k]]
        return reward

    def stack(self, genomes: list[dict | None], seeds: int) -> Genes:
        """Genes for a batch: each genome's row repeated for its ``seeds``; None is an empty
        slot (the first genome's genes, inactive)."""
        filler = next(g for g in genomes if g is not None)
        rows = [self.genes(g if g is not None else filler, g is not None) for g in genomes]
        return Genes(*(np.repeat(np.stack(col), seeds, axis=0) for col in zip(*rows)))


def load_library(task, transitions) -> Library:
    """The library of ``task`` (its family's genes and its ``offline`` hints) loaded as one
    restricted program, its feature sizes read on a real state; Rejected if it does not run."""
    if task.family not in LIBRARIES or not task.offline:
        raise ValueError(f"task {task.name} has no gene library (family {task.family!r}, "
                         "offline hints); genomes as data need one")
    family = LIBRARIES[task.family]
    hints = task.offline
    features = family.feature_names(hints)
    terms = list(family.reward_terms(hints))
    source = family.render_library(hints)
    feature_fns = load_function(source, "library", "library_features", task.constants)()
    term_fns = load_function(source, "library", "library_terms", task.constants)()
    view = task.sense or (lambda state: state)
    states, actions, next_states = transitions
    one = jax.tree.map(lambda x: x[0], states)
    shapes = [jax.eval_shape(lambda s, fn=fn: fn(view(s)), one) for fn in feature_fns]
    bad = [f for f, s in zip(features, shapes) if len(s.shape) != 1]
    if len(shapes) != len(features) or bad:
        raise Rejected("shape", f"the library's features {bad} are not 1-D")
    lib = Library(family, hints, features, [int(s.shape[0]) for s in shapes], terms, source,
                  feature_fns, term_fns, view)
    nxt = jax.tree.map(lambda x: x[0], next_states)
    out = [jax.eval_shape(fn, one, actions[0], nxt, jnp.float32(1.0)) for fn in term_fns]
    wrong = [t for t, o in zip(terms, out) if np.prod(o.shape) != 1]
    if len(out) != len(terms) or wrong:
        raise Rejected("shape", f"the library's terms {wrong} are not scalars")
    return lib


def _scalar(x):
    return jnp.reshape(x, ()).astype(jnp.float32)


def _where_on(on, fn, size: int, state):
    """``fn(state)`` if ``on``, else zeros: a branch that skips the work where ``on`` is one
    genome's, a select where it is batched."""
    return jax.lax.cond(on, fn, lambda s: jnp.zeros(size, jnp.float32), state)


def nonfinite_genes(lib: Library, genome: dict, features, terms) -> list[str]:
    """The genome's genes that gave a NaN or inf on the sample transitions (``features``:
    (N, full_dim), ``terms``: (N, T) at weight 1, from :func:`sample_outputs`)."""
    at = lib.offsets()
    bad = [f for f in genome["obs"] if not np.isfinite(features[:, slice(*at[f])]).all()]
    return bad + [t for t in genome["reward"]
                  if not np.isfinite(terms[:, lib.terms.index(t)]).all()]


def sample_outputs(lib: Library, transitions):
    """Every feature and term (weight 1) on the sample transitions, as NumPy arrays."""
    states, actions, next_states = transitions
    def one(s, a, n):
        f = jnp.concatenate([fn(lib.view(s)) for fn in lib.feature_fns])
        t = jnp.stack([_scalar(fn(s, a, n, jnp.float32(1.0))) for fn in lib.term_fns])
        return f, t
    f, t = jax.jit(jax.vmap(one))(states, actions, next_states)
    return np.asarray(f), np.asarray(t)
