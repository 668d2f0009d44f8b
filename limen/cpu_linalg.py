"""A Cholesky factorisation for the CPU that cannot wedge XLA's thread pool.

jaxlib lowers a batched Cholesky on the CPU to LAPACK's potrf through an FFI call that
splits a large batch into tasks on XLA's intra-op pool and then blocks its own pool
thread until they finish. When every pool thread is inside such a call at once (two on a
2-core machine; two were seen inside one MJX training step), no thread is left to run
the tasks and training hangs for good, the CPU idle: panda-track did so on a 2-core CPU
in each of three runs, about 6 CPU-minutes in.

``install()`` lowers small real factorisations on the CPU to ordinary XLA ops over the
batch instead, and batched triangular solves (whose LAPACK kernel fans out the same
way) likewise; at MJX's sizes both run about as fast as LAPACK (bench/bench_cpu_linalg.py).
Other platforms, complex and large matrices, and single solves keep JAX's lowering.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

MAX_UNROLLED = 32  # columns; the factorisation is unrolled, so compile time grows with n

_installed = False


def cholesky_by_columns(a):
    """Lower Cholesky factor of each matrix in ``a`` (..., n, n), reading only its lower
    triangle; a matrix that is not positive definite comes back all NaN, as from JAX's."""
    n = a.shape[-1]
    below = jnp.arange(n)
    cols, ok = [], jnp.ones(a.shape[:-2], bool)
    for j in range(n):
        v = a[..., :, j]
        for c in cols:
            v = v - c * c[..., j:j + 1]
        pivot = v[..., j:j + 1]
        ok = ok & (pivot[..., 0] > 0)
        cols.append(jnp.where(below >= j, v / jnp.sqrt(pivot), 0))
    factor = jnp.stack(cols, axis=-1)
    return jnp.where(ok[..., None, None], factor, jnp.nan)


def solve_triangular_by_rows(a, b, *, left_side, lower, transpose_a, conjugate_a=False,
                             unit_diagonal=False):
    """``lax.linalg.triangular_solve`` for real ``a`` (..., n, n), unrolled by rows:
    op(a) x = b (left_side) or x op(a) = b, reading only a's ``lower``/upper triangle."""
    del conjugate_a  # real matrices only (see install)
    swap = lambda m: jnp.swapaxes(m, -1, -2)  # noqa: E731
    if not left_side:  # x op(a) = b  <=>  op(a)^T x^T = b^T
        return swap(solve_triangular_by_rows(a, swap(b), left_side=True, lower=lower,
                                             transpose_a=not transpose_a,
                                             unit_diagonal=unit_diagonal))
    m = swap(a) if transpose_a else a
    n = m.shape[-1]
    order = range(n) if lower != transpose_a else range(n - 1, -1, -1)  # m lower: forward
    x, done = [None] * n, []
    for i in order:
        r = b[..., i, :]
        for k in done:
            r = r - m[..., i, k, None] * x[k]
        x[i] = r if unit_diagonal else r / m[..., i, i, None]
        done.append(i)
    return jnp.stack(x, axis=-2)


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
    unrolled = mlir.lower_fun(cholesky_by_columns, multiple_results=False)
    by_rows = mlir.lower_fun(solve_triangular_by_rows, multiple_results=False)

    def small_real(aval):
        return 0 < aval.shape[-1] <= MAX_UNROLLED and jnp.issubdtype(aval.dtype, jnp.floating)

    def cholesky(ctx, x):
        if small_real(ctx.avals_in[0]):
            return unrolled(ctx, x)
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
