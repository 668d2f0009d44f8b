"""Every check stage rejects what it should, with a message that says what to change."""

import numpy as np
import pytest

from limen.training.evaluate import _transitions, check, sample_transitions
from limen.safety.program import Interface, Rejected, combine, reward_node_count

GOOD_REWARD = """
import jax.numpy as jnp
def compute_reward(state, action, next_state):
    return jnp.float32(0.0)
"""
GOOD_OBS = """
import jax.numpy as jnp
def get_observation(state):
    return state.agent.position.astype(jnp.float32)
"""


def rejected(task, obs=GOOD_OBS, rew=GOOD_REWARD) -> Rejected:
    with pytest.raises(Rejected) as info:
        check(task, Interface(obs, rew))
    return info.value


def test_syntax_error_names_line(easy):
    e = rejected(easy, obs="def get_observation(state)\n    return 1\n")
    assert e.stage == "syntax" and "line 1" in e.message


@pytest.mark.parametrize("src,needle", [
    ("import os\ndef get_observation(state):\n    return os.getcwd()", "import os"),
    ("from subprocess import run\ndef get_observation(state):\n    return 1", "subprocess"),
    ("def get_observation(state):\n    return open('/etc/passwd').read()", "open"),
    ("def get_observation(state):\n    return eval('1')", "eval"),
    ("def get_observation(state):\n    return getattr(state, 'grid')", "getattr"),
    ("def get_observation(state):\n    return state.__class__", "__class__"),
    ("import jax.numpy as jnp\ndef get_observation(state):\n    return jnp.load('x.npy')", ".load"),
    ("import jax\ndef get_observation(state):\n    jax.debug.print('x')\n    return 1", ".debug"),
    ("class A:\n    pass\ndef get_observation(state):\n    return 1", "class"),
    ("def get_observation(state):\n    return __builtins__", "__builtins__"),
])
def test_policy_rejects_escape_hatches(easy, src, needle):
    e = rejected(easy, obs=src)
    assert e.stage == "policy" and needle in e.message


def test_missing_function_is_a_load_error(easy):
    e = rejected(easy, rew="def reward(state, action, next_state):\n    return 0.0\n")
    assert e.stage == "load" and "compute_reward" in e.message


def test_top_level_failure_is_a_load_error(easy):
    e = rejected(easy, obs="X = 1 / 0\ndef get_observation(state):\n    return X\n")
    assert e.stage == "load" and "ZeroDivisionError" in e.message


@pytest.mark.parametrize("body,needle", [
    ("return state.grid.astype(jnp.float32)", "1-D"),
    ("return jnp.zeros(600)", "600"),
    ("return 1.0", "1-D"),
    ("return state.grid.reshape(-1) + 1j", "complex"),
])
def test_observation_shape_and_dtype(easy, body, needle):
    e = rejected(easy, obs=f"import jax.numpy as jnp\ndef get_observation(state):\n    {body}\n")
    assert e.stage == "shape" and needle in e.message


def test_reward_must_be_scalar(easy):
    rew = "import jax.numpy as jnp\ndef compute_reward(s, a, n):\n    return jnp.ones(3)\n"
    e = rejected(easy, rew=rew)
    assert e.stage == "shape" and "scalar" in e.message


def test_python_if_on_traced_value_is_a_jit_error(easy):
    obs = ("import jax.numpy as jnp\ndef get_observation(state):\n"
           "    if state.agent.position[0] > 3:\n        return jnp.ones(2)\n"
           "    return jnp.zeros(2)\n")
    e = rejected(easy, obs=obs)
    assert e.stage == "jit" and "jnp.where" in e.message


def test_nan_observation_and_reward_are_caught(easy):
    obs = ("import jax.numpy as jnp\ndef get_observation(state):\n"
           "    return jnp.log(state.agent.position.astype(jnp.float32) - 100.0)\n")
    assert rejected(easy, obs=obs).stage == "finite"
    rew = ("import jax.numpy as jnp\ndef compute_reward(s, a, n):\n"
           "    return 1.0 / (n.step_num - n.step_num)\n")
    assert rejected(easy, rew=rew).stage == "finite"


PAPER_STYLE = '''
import jax
import jax.numpy as jnp

PYRAMID = 5
BLUE = 3
DIRECTIONS = jnp.array([(-1, 0), (0, 1), (1, 0), (0, -1)], dtype=jnp.int32)


def _blue_pyramid(grid):
    H, W = grid.shape[:2]
    yy, xx = jnp.meshgrid(jnp.arange(H), jnp.arange(W), indexing="ij")
    mask = (grid[:, :, 0] == PYRAMID) & (grid[:, :, 1] == BLUE)
    n = jnp.maximum(jnp.sum(mask), 1)
    return jnp.sum(yy * mask) / n, jnp.sum(xx * mask) / n


def get_observation(state):
    y, x = _blue_pyramid(state.grid)
    pos = state.agent.position.astype(jnp.float32)
    return jnp.concatenate([pos / 8.0, jnp.array([y - pos[0], x - pos[1]]) / 8.0,
                            jax.nn.one_hot(state.agent.direction, 4)])


def compute_reward(state, action, next_state):
    y0, x0 = _blue_pyramid(state.grid)
    d0 = jnp.abs(state.agent.position[0] - y0) + jnp.abs(state.agent.position[1] - x0)
    d1 = jnp.abs(next_state.agent.position[0] - y0) + jnp.abs(next_state.agent.position[1] - x0)
    held = (next_state.agent.pocket[0] == PYRAMID) & (next_state.agent.pocket[1] == BLUE)
    return jax.lax.select(held, 10.0, 0.5 * (d0 - d1) - 0.005)
'''


def test_paper_style_interface_runs_unchanged(easy):
    c = check(easy, Interface.from_text(PAPER_STYLE))
    assert c.obs_dim == 8
    assert c.reward_nodes == reward_node_count(PAPER_STYLE) > 40


def test_reward_node_count_counts_compute_reward_only():
    small = "def helper(x):\n    return x + 1 + 2 + 3\ndef compute_reward(s, a, n):\n    return 1\n"
    assert reward_node_count(small) == reward_node_count("def compute_reward(s, a, n):\n    return 1\n")


def test_default_observation_is_xminigrid_7x7_view(easy, hard):
    import jax
    from xminigrid.core.observation import transparent_field_of_view

    for task in (easy, hard):
        c = check(task, Interface(task.default_observation, task.default_reward))
        nexts = _transitions(task)[2]  # the states the check ran on (jitted: eager vmap is slow)
        ours = np.asarray(jax.jit(jax.vmap(c.get_observation))(nexts))
        theirs = np.asarray(jax.jit(jax.vmap(
            lambda s: transparent_field_of_view(s.grid, s.agent, 7, 7)))(nexts))
        expected = np.concatenate([theirs[..., 0].reshape(len(theirs), -1) / 12.0,
                                   theirs[..., 1].reshape(len(theirs), -1) / 11.0], axis=1)
        assert c.obs_dim == 98
        np.testing.assert_allclose(ours, expected, rtol=1e-6)


def test_combine_keeps_each_programs_helpers(easy):
    obs = ("import jax.numpy as jnp\nSCALE = 2.0\ndef helper(s):\n    return s.agent.position * SCALE\n"
           "def get_observation(state):\n    return helper(state).astype(jnp.float32)\n")
    rew = ("import jax.numpy as jnp\nSCALE = -1.0\ndef helper(s):\n    return SCALE\n"
           "def get_observation(state):\n    return jnp.zeros(1)\n"
           "def compute_reward(state, action, next_state):\n    return helper(state) * 1.0\n")
    separate = check(easy, Interface(obs, rew))
    joined = check(easy, Interface.from_text(combine(Interface(obs, rew), "header")))
    states, actions, nexts = sample_transitions(easy, envs=2, steps=4)
    import jax
    np.testing.assert_allclose(jax.vmap(joined.get_observation)(states),
                               jax.vmap(separate.get_observation)(states))
    np.testing.assert_allclose(jax.vmap(joined.compute_reward)(states, actions, nexts),
                               jax.vmap(separate.compute_reward)(states, actions, nexts))
    assert joined.obs_dim == 2


def test_checks_together_give_each_programs_own_verdict(easy):
    """check-task's one compile for many programs: each verdict is the one run_checks
    gives that program alone (notes, or the Rejected naming its stage)."""
    from limen.safety.program import run_checks, run_checks_together, trace_interface
    from limen.training.evaluate import _transitions

    def phi(expr):
        return f"import jax.numpy as jnp\ndef get_observation(state):\n    return {expr}\n"

    reward = "def compute_reward(state, action, next_state):\n    return 0.0\n"
    trans = _transitions(easy)
    programs = [trace_interface(Interface(phi(e), reward), easy.constants, lambda: trans)
                for e in ("state.agent.position.astype(jnp.float32)",
                          "jnp.log(state.agent.position.astype(jnp.float32) - 100.0)",
                          "state.agent.position.astype(jnp.float32) * 1e5")]
    together = run_checks_together(programs, *trans)
    assert together[0] == [] and "reach" in together[2][0]
    assert isinstance(together[1], Rejected) and together[1].stage == "finite"
    alone = []
    for p in programs:
        try:
            alone.append(run_checks(p, *trans))
        except Rejected as e:
            alone.append(e)
    assert together[0] == alone[0] and together[2] == alone[2]
    assert together[1].message == alone[1].message


def test_checks_together_fall_back_to_one_compile_each_and_name_the_broken_one(easy):
    """A program that breaks the joint compile is judged alone, as are the others: the
    good one keeps its verdict, the broken one gets its own rejection."""
    from limen.safety.program import Checked, run_checks_together, trace_interface
    from limen.training.evaluate import _transitions

    trans = _transitions(easy)
    good = trace_interface(Interface(easy.default_observation, easy.default_reward),
                           easy.constants, lambda: trans)

    def broken(state):
        raise ValueError("boom")

    bad = Checked(broken, good.compute_reward, 1, 1)
    together = run_checks_together([good, bad], *trans)
    assert together[0] == []
    assert isinstance(together[1], Rejected) and "ValueError: boom" in together[1].message
