"""The CPU Cholesky that MuJoCo tasks use (limen/training/cpu_linalg.py): same factors and
failure rule as JAX's LAPACK lowering, no LAPACK call left in a batched factorisation,
the cases it leaves to JAX, and where it is installed: by the entry points that run a
task (the sandboxed worker's jobs, the command line), never by loading one."""

import os
import subprocess
import sys

import numpy as np
import pytest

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


# A user's task outside the MuJoCo family: its step factorises a batch of matrices.
USER_TASK = """
import jax.numpy as jnp
from limen.core.task import Budget, EnvStep, Task


def step(key, state, action):
    factor = jnp.linalg.cholesky(state + 0.1 * jnp.eye(6))
    return EnvStep(factor @ factor.T, jnp.bool_(False), jnp.bool_(False), jnp.zeros(1))


TASK = Task(name="spd", description="", state_doc="", default_observation="",
            default_reward="", reset=lambda key: jnp.eye(6), step=step,
            success=lambda metric_sum, length, last: metric_sum[0] > 0, num_actions=2,
            action_dim=None, max_steps=10, budget=Budget(64, 64, 0.0))
"""
COUNT_LAPACK = ("import jax, jax.numpy as jnp\n"
                "x = jnp.broadcast_to(jnp.eye(6, dtype=jnp.float32), (512, 6, 6))\n"
                "print(jax.jit(jnp.linalg.cholesky).lower(x).as_text().count('lapack'))\n")


def _fresh_process(code: str, tmp_path) -> int:
    """LAPACK calls in a batched Cholesky after ``code``, in a process of its own (this one
    installed the lowering in conftest)."""
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", code + COUNT_LAPACK], capture_output=True,
                         text=True, env=env, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    return int(out.stdout.strip().splitlines()[-1])


def test_loading_a_task_leaves_jax_as_it_is(tmp_path):
    # Explicit, not a side effect of loading a task; and a fresh process lowers to LAPACK
    # until something installs ours, so the zeros the tests below expect mean something.
    task = tmp_path / "spd_task.py"
    task.write_text(USER_TASK)
    code = f"from limen.core.task import load_task\nload_task({str(task)!r})\n"
    assert _fresh_process(code, tmp_path) > 0


@pytest.mark.parametrize("command", [
    ["eval", "--task", "no-such-task", "--interface", "interface.py"],
    ["score", "empty-bag", "--interface", "interface.py"],
    ["evolve", "--task", "no-such-task", "--out", "run"],
    ["ablate", "--task", "no-such-task", "--out", "ablation", "--configs", "default"],
])
def test_the_commands_that_run_a_task_install_the_lowering(command, tmp_path):
    # files that are there: a missing one stops the command at parse time, before main
    # installs anything (and before anything could run)
    (tmp_path / "interface.py").write_text("")
    (tmp_path / "empty-bag").mkdir()
    code = ("from limen import cli\n"
            "try:\n"
            f"    cli.main({command!r})\n"
            "except (Exception, SystemExit):\n"
            "    pass  # stopped at the missing task or the empty bag, after main's start\n")
    assert _fresh_process(code, tmp_path) == 0


def _job_kwargs(job: str, tmp_path) -> dict:
    task = tmp_path / "spd_task.py"
    task.write_text(USER_TASK)
    if job == "warm_job":
        return {"task": str(task)}
    candidate = {"task": "no-such-task", "observation": "", "reward": "", "budget": {},
                 "ppo": {}, "seed": 0}
    if job == "evaluate_job":
        return candidate
    policy = tmp_path / "policy"
    policy.mkdir()
    (policy / "policy.json").write_text("{}")  # skips its training: the rollout's own start
    return {**candidate, "policy_dir": str(policy)}


@pytest.mark.parametrize("target", ["limen.training.evaluate:warm_job",
                                    "limen.jobs.evaluate:evaluate_job",
                                    "limen.jobs.sim:rollout_job"])
def test_every_jax_job_of_the_sandboxed_worker_installs_the_lowering(target, tmp_path):
    from limen.safety.sandbox import Limits, Worker

    job = target.rsplit(":", 1)[1]
    with Worker(Limits(seconds=300, memory_mb=4000)) as w:  # a fresh child
        out = w.run("sandbox_jobs:lapack_calls_after",
                    {"target": target, "kwargs": _job_kwargs(job, tmp_path)})
    assert out.ok, out.error
    lapack, error = out.value
    if job == "warm_job":  # it sampled the user's task
        assert error == ""
    else:  # stopped at the unknown task: past the job's start, before any JAX work
        assert error.startswith("ValueError: unknown task 'no-such-task'"), error
    assert lapack == 0
