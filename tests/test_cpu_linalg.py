"""The CPU Cholesky that MuJoCo tasks use (limen/training/cpu_linalg.py): same factors and
failure rule as JAX's LAPACK lowering, no LAPACK call left in a batched factorisation,
and the cases it leaves to JAX."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import jax
import jax.numpy as jnp

from limen.training import cpu_linalg


def _spd(batch, n, seed=0):
    m = np.random.default_rng(seed).normal(size=(batch, n, n))
    return m @ m.transpose(0, 2, 1) + n * np.eye(n)


def _lowered(x):
    return jax.jit(jnp.linalg.cholesky).lower(x).as_text()


def test_factors_match_numpy_and_read_only_the_lower_triangle():
    a = _spd(16, 9)
    noisy_upper = a + np.triu(np.full((9, 9), 7.0), 1)  # potrf ignores the upper triangle
    got = np.asarray(jax.jit(cpu_linalg.cholesky_by_columns)(jnp.asarray(noisy_upper)))
    np.testing.assert_allclose(got, np.linalg.cholesky(a), rtol=1e-5, atol=1e-5)


def test_a_matrix_that_is_not_positive_definite_comes_back_all_nan_alone():
    a = _spd(3, 5)
    a[1, 2, 2] = -50.0
    got = np.asarray(cpu_linalg.cholesky_by_columns(jnp.asarray(a, jnp.float32)))
    assert np.isnan(got[1]).all()
    assert np.isfinite(got[[0, 2]]).all()


def test_installed_lowering_has_no_lapack_call_for_small_real_batches():
    assert cpu_linalg.install()
    x = jnp.asarray(_spd(4096, 18), jnp.float32)  # a batch LAPACK's kernel would fan out
    assert "lapack" not in _lowered(x)
    np.testing.assert_allclose(np.asarray(jnp.linalg.cholesky(x)),
                               np.linalg.cholesky(np.asarray(x, np.float64)), rtol=1e-4, atol=1e-4)
    # Left to JAX: large matrices and complex ones.
    assert "lapack" in _lowered(jnp.asarray(_spd(2, cpu_linalg.MAX_N + 1), jnp.float32))
    assert "lapack" in _lowered(jnp.asarray(_spd(2, 4), jnp.complex64))


def test_batched_triangular_solves_leave_lapack_and_agree():
    import jax.scipy.linalg as jsl

    assert cpu_linalg.install()
    a = _spd(256, 18)
    c = jnp.asarray(np.linalg.cholesky(a), jnp.float32)
    b = jnp.ones((256, 18), jnp.float32)
    solve = jax.vmap(lambda c, b: jsl.cho_solve((c, True), b))
    assert "lapack" not in jax.jit(solve).lower(c, b).as_text()
    np.testing.assert_allclose(np.asarray(solve(c, b)), np.linalg.solve(a, np.ones((256, 18, 1)))[..., 0],
                               rtol=1e-4, atol=1e-5)
    single = jax.jit(lambda c, b: jsl.cho_solve((c, True), b)).lower(c[0], b[0]).as_text()
    assert "lapack" in single  # one solve does not fan out: LAPACK's stays


def test_row_by_row_solve_matches_scipy_in_every_form():
    from scipy.linalg import solve_triangular

    rng = np.random.default_rng(1)
    a = rng.normal(size=(6, 7, 7)) + 7 * np.eye(7)
    b_left, b_right = rng.normal(size=(6, 7, 3)), rng.normal(size=(6, 3, 7))
    for lower in (True, False):
        for transpose_a in (True, False):
            for unit in (True, False):
                kw = dict(lower=lower, transpose_a=transpose_a, unit_diagonal=unit)
                got = cpu_linalg.solve_triangular_by_rows(a, b_left, left_side=True, **kw)
                want = [solve_triangular(a[i], b_left[i], lower=lower, trans=int(transpose_a),
                                         unit_diagonal=unit) for i in range(6)]
                np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5, err_msg=str(kw))
                got = cpu_linalg.solve_triangular_by_rows(a, b_right, left_side=False, **kw)
                # x op(a) = b  <=>  op(a)^T x^T = b^T
                want = [solve_triangular(a[i], b_right[i].T, lower=lower,
                                         trans=int(not transpose_a), unit_diagonal=unit).T
                        for i in range(6)]
                np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5, err_msg=str(kw))


def test_loading_any_task_file_installs_the_lowering(tmp_path):
    # A user's task outside the MuJoCo family gets the same protection: load_task installs it.
    task = tmp_path / "my_task.py"
    task.write_text("TASK = object()\n")
    code = (
        "import jax, jax.numpy as jnp\n"
        "from limen.task import load_task\n"
        f"load_task({str(task)!r})\n"
        "x = jnp.broadcast_to(jnp.eye(6, dtype=jnp.float32), (512, 6, 6))\n"
        "print(jax.jit(jnp.linalg.cholesky).lower(x).as_text().count('lapack'))\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120, cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "0"
