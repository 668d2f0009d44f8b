"""A Cholesky factorisation for the CPU that cannot wedge XLA's thread pool.

jaxlib lowers a batched Cholesky on the CPU to LAPACK's potrf through an FFI call that
splits a large batch into tasks on XLA's intra-op pool and then blocks its own pool
thread until they finish. When every pool thread is inside such a call at once (two on a
2-core machine; two were seen inside one MJX training step), no thread is left to run
the tasks and training hangs for good, the CPU idle: panda-track did so on a 2-core CPU
in each of three runs, about 6 CPU-minutes in.

``install()`` lowers small real factorisations on the CPU to ordinary XLA ops over the
batch instead (a loop over columns, each step one batched matrix-vector product), and
batched triangular solves, whose LAPACK kernel fans out the same way, likewise (a loop
over rows). A batched MJX Go1 step runs at 0.83x LAPACK's speed and compiles in 1.07x
its time on a 2-core CPU (bench/bench_cpu_linalg.py, results/README.md).
Other platforms, complex and large matrices, and single solves keep JAX's lowering.

Where it is installed: explicitly, once, where a process starts its JAX work, and never as
a side effect of loading a task (a user's task outside the MuJoCo family needs it as much):

    the sandboxed worker's JAX jobs   evaluate_job, warm_job, rollout_job, before anything else
    the limen command line            main(), for evolve, ablate, eval and score
    the ROS nodes                     main() of evolve, sim and phi
    scripts                           the bench/*.py that run a task in their own process,
                                      bags/make_samples.py
    the test session                  tests/conftest.py

A script of your own that runs a task on the CPU calls ``install()`` before its first jit.
tests/test_cpu_linalg.py checks the worker's jobs and the command line.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax import lax

MAX_N = 32  # larger matrices keep LAPACK (its blocked kernels win there; Go1 factorises 18 x 18)

_installed = False


def cholesky_by_columns(a):
    """Lower Cholesky factor of each matrix in ``a`` (..., n, n), a column per loop step,
    reading only the lower triangle; a matrix that is not positive definite comes back
    all NaN, as from JAX's."""
    n = a.shape[-1]
    rows = jnp.arange(n)

    def column(j, carry):
        factor, ok = carry  # columns j.. still zero
        row_j = lax.dynamic_index_in_dim(factor, j, axis=-2, keepdims=False)
        v = lax.dynamic_index_in_dim(a, j, axis=-1, keepdims=False)
        v = v - jnp.einsum("...ik,...k->...i", factor, row_j)
        pivot = lax.dynamic_index_in_dim(v, j, axis=-1, keepdims=True)
        col = jnp.where(rows >= j, v / jnp.sqrt(pivot), 0)
        return (lax.dynamic_update_index_in_dim(factor, col[..., :, None], j, axis=-1),
                ok & (pivot[..., 0] > 0))

    factor, ok = lax.fori_loop(0, n, column, (jnp.zeros_like(a), jnp.ones(a.shape[:-2], bool)))
    return jnp.where(ok[..., None, None], factor, jnp.nan)


def solve_triangular_by_rows(a, b, *, left_side, lower, transpose_a, conjugate_a=False,
                             unit_diagonal=False):
    """``lax.linalg.triangular_solve`` for real ``a`` (..., n, n), a row per loop step:
    op(a) x = b (left_side) or x op(a) = b, reading only a's ``lower``/upper triangle."""
    del conjugate_a  # real matrices only (see install)
    swap = lambda m: jnp.swapaxes(m, -1, -2)  # noqa: E731
    if not left_side:  # x op(a) = b  <=>  op(a)^T x^T = b^T
        return swap(solve_triangular_by_rows(a, swap(b), left_side=True, lower=lower,
                                             transpose_a=not transpose_a,
                                             unit_diagonal=unit_diagonal))
    off = jnp.tril(a, -1) if lower else jnp.triu(a, 1)
    m = swap(off) if transpose_a else off
    diag = jnp.diagonal(a, axis1=-2, axis2=-1)
    n = a.shape[-1]
    forward = lower != transpose_a  # op(a) is lower: rows first to last

    def row(k, x):  # rows not solved yet are zero in x
        i = k if forward else n - 1 - k
        r = lax.dynamic_index_in_dim(b, i, axis=-2, keepdims=False) - jnp.einsum(
            "...k,...kc->...c", lax.dynamic_index_in_dim(m, i, axis=-2, keepdims=False), x)
        if not unit_diagonal:
            r = r / lax.dynamic_index_in_dim(diag, i, axis=-1, keepdims=True)
        return lax.dynamic_update_index_in_dim(x, r[..., None, :], i, axis=-2)

    return lax.fori_loop(0, n, row, jnp.zeros_like(b))


def install() -> bool:
    """Route this process's CPU lowerings of batched factorisations and triangular solves
    (as in ``jax.scipy.linalg.cho_solve``) around LAPACK (idempotent). False where this JAX
    lacks the lowerings to fall back on, which is then left alone."""
    global _installed
    if _installed:
        return True
    try:
        from jax._src.lax import linalg as jax_linalg
        from jax.interpreters import mlir
        lapack_cholesky = jax_linalg._cholesky_cpu_lowering
        lapack_solve = jax_linalg._triangular_solve_cpu_lower
    except (ImportError, AttributeError):
        return False
    by_columns = mlir.lower_fun(cholesky_by_columns, multiple_results=False)
    by_rows = mlir.lower_fun(solve_triangular_by_rows, multiple_results=False)

    def small_real(aval):
        return 0 < aval.shape[-1] <= MAX_N and jnp.issubdtype(aval.dtype, jnp.floating)

    def cholesky(ctx, x):
        if small_real(ctx.avals_in[0]):
            return by_columns(ctx, x)
        return lapack_cholesky(ctx, x)

    def triangular_solve(ctx, a, b, **params):
        a_aval = ctx.avals_in[0]
        # A batch (which LAPACK's kernel would fan out) of small real matrices.
        if math.prod(a_aval.shape[:-2]) > 1 and small_real(a_aval):
            return by_rows(ctx, a, b, **params)
        return lapack_solve(ctx, a, b, **params)

    mlir.register_lowering(jax_linalg.cholesky_p, cholesky, platform="cpu")
    mlir.register_lowering(jax_linalg.triangular_solve_p, triangular_solve, platform="cpu")
    _installed = True
    return True
