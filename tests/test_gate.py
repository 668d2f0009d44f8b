"""The policy gate decides by reference: denied JAX APIs are denied when reached from the
modules (directly, through imports and aliases, however a module is smuggled), while the
same names on lists, dicts and strings are ordinary Python."""

import jax
import numpy as np
import pytest

from limen.training.evaluate import check, sample_transitions
from limen.safety.program import Interface, Rejected, check_static

REWARD = "def compute_reward(state, action, next_state):\n    return 0.0\n"

# Paper-style: build features in Python containers, then concatenate.
PAPER_OBS = '''
import jax
import jax.numpy as jnp

SCALES = {"pocket": 12.0, "grid": 12.0}


def get_observation(state):
    features = []
    features.append(state.agent.position.astype(jnp.float32) / 8.0)
    features.extend([jax.nn.one_hot(state.agent.direction, 4)])
    features.insert(0, jnp.asarray([state.step_num / 80.0], jnp.float32))
    parts = {"pocket": state.agent.pocket.astype(jnp.float32)}
    parts.update({"grid": state.grid[..., 0].reshape(-1).astype(jnp.float32)})
    order = " ".join(["Pocket", "Grid"]).lower().split()
    for key in order:
        if key.startswith("p") or key.replace("g", "G") == "Grid":
            features.append(parts.get(key) / SCALES.get(key, 1.0))
    return jnp.concatenate(features)
'''
PAPER_REWARD = '''
import jax.numpy as jnp

WEIGHTS = {"step": -0.01}


def compute_reward(state, action, next_state):
    weights = dict(WEIGHTS)
    weights.update({"hold": 1.0})
    terms = [jnp.float32(weights.get("step", 0.0))]
    terms.extend([weights["hold"] * (next_state.agent.pocket[0] == PYRAMID)])
    for name, w in sorted(weights.items()):
        terms.append(0.0 * w)
    return sum(terms)
'''


def test_paper_style_list_dict_and_string_methods_pass_every_stage(easy):
    c = check(easy, Interface(PAPER_OBS, PAPER_REWARD))
    assert c.obs_dim == 1 + 2 + 4 + 2 + 81  # step, position, direction, pocket, grid
    states, actions, nexts = sample_transitions(easy, envs=2, steps=4, seed=1)
    obs = np.asarray(jax.jit(jax.vmap(c.get_observation))(states))
    np.testing.assert_allclose(obs[:, 0], np.asarray(states.step_num) / 80.0, rtol=1e-6)
    np.testing.assert_allclose(obs[:, 1:3], np.asarray(states.agent.position) / 8.0, rtol=1e-6)
    rew = np.asarray(jax.vmap(c.compute_reward)(states, actions, nexts))
    nearest = np.min(np.abs(rew[:, None] - np.array([-0.01, 0.99])), axis=1)
    assert rew.shape == (len(obs),) and np.all(nearest < 1e-5)


@pytest.mark.parametrize("src", [
    "import jax.numpy as np\nm = jnp\nn = m\nfrom jax import numpy as j2, lax\n"
    "def get_observation(state):\n    return np.zeros(2) + n.ones(2) + j2.zeros(2) + lax.abs(1)\n",
    "import functools\ndef get_observation(state):\n"
    "    f = functools.partial(jnp.where, True)\n"
    "    return jax.vmap(jnp.sum)(jnp.ones((2, 2))) + f(1.0, 0.0) + jnp.linalg.norm(1.0)\n",
    "def get_observation(state):\n    x = jnp.ones(2)\n    x = x.at[0].set(2.0)\n"
    "    return x.astype(jnp.float32).reshape(-1) * isinstance(x, jax.Array)\n",
])
def test_modules_used_by_attribute_or_plain_alias_pass(src):
    check_static(Interface(src, REWARD))


def _policy_rejection(src: str) -> str:
    with pytest.raises(Rejected) as e:
        check_static(Interface(src, REWARD))
    assert e.value.stage == "policy", e.value
    return e.value.message


@pytest.mark.parametrize("src,needle", [
    # reached from the modules
    ("def get_observation(state):\n    jnp.save('x', 1)\n    return 1", "`jnp.save`"),
    ("def get_observation(state):\n    return jax.numpy.savez('x')", "`jax.numpy.savez`"),
    ("def get_observation(state):\n    jax.profiler.start_trace('x')\n    return 1",
     "`jax.profiler`"),
    ("def get_observation(state):\n    return jax.debug.callback(print)", "`jax.debug"),
    ("def get_observation(state):\n    return jax.pure_callback(print, 1)", "pure_callback"),
    ("def get_observation(state):\n    jax.config.update('jax_enable_x64', True)\n    return 1",
     "`jax.config`"),
    # through imports
    ("from jax import extend\ndef get_observation(state):\n    return 1", "import extend"),
    ("from jax import debug\ndef get_observation(state):\n    return 1", "import debug"),
    ("from jax.numpy import save\ndef get_observation(state):\n    return 1", "import save"),
    ("import jax.extend as je\ndef get_observation(state):\n    return 1", "jax.extend"),
    ("import jax.numpy as np\ndef get_observation(state):\n    return np.load('x')",
     "jax.numpy.load"),
    ("from jax import *\ndef get_observation(state):\n    return 1", "import *"),
    ("from jax import _src\ndef get_observation(state):\n    return 1", "_src"),
    # through names bound to modules, in any order
    ("e = jax.extend\ndef get_observation(state):\n    return 1", "`jax.extend`"),
    ("m = jnp\ndef get_observation(state):\n    m.save('x', 1)\n    return 1",
     "jax.numpy.save"),
    ("def get_observation(state):\n    b.load('x')\n    return 1\nc = jnp\na, b = 1, c",
     "jax.numpy.load"),
    ("from jax import numpy as j\ns = j.save\ndef get_observation(state):\n    return 1",
     "jax.numpy.save"),
    # smuggled where the gate cannot follow: rejected whatever is done with it
    ("def get_observation(state, m=jnp):\n    return m.save('x', 1)", "used as a value"),
    ("def helper():\n    return jnp\ndef get_observation(state):\n    return helper().save('x')",
     "used as a value"),
    ("M = [jnp]\ndef get_observation(state):\n    return M[0].save('x', 1)", "used as a value"),
    ("M = {'np': jax.numpy}\ndef get_observation(state):\n    return M['np'].load('x')",
     "used as a value"),
    ("def f(m):\n    return m.save('x', 1)\ndef get_observation(state):\n    return f(jnp)",
     "used as a value"),
    ("import functools\ndef get_observation(state):\n"
     "    return functools.reduce(lambda a, b: b, [jax, jnp]).save('x', 1)", "used as a value"),
    ("def get_observation(state):\n    m, = (jnp,)\n    return m.save('x', 1)", "jax.numpy.save"),
    ("def get_observation(state):\n    return (m := jnp).save('x', 1)", "used as a value"),
    ("def get_observation(state):\n    return (jnp if state else jax).save('x')",
     "used as a value"),
    ("def get_observation(state):\n    for m in (jnp,):\n        m.save('x', 1)\n    return 1",
     "used as a value"),
    ("def get_observation(state):\n    return (lambda: jnp)().save('x', 1)", "used as a value"),
    # changing a library, and names banned on every value
    ("jnp.mean = lambda x: 1.0\ndef get_observation(state):\n    return 1", "changes a module"),
    ("def get_observation(state):\n    return '{0.grid}'.format(state)", "`.format`"),
    ("def get_observation(state):\n    return jnp.zeros(3).devices()", "`.devices`"),
])
def test_denied_apis_are_rejected_however_they_are_reached(src, needle):
    message = _policy_rejection(src)
    assert needle in message, message


def test_a_name_that_may_be_a_module_is_judged_as_one():
    # `m` is a module in one function and a list in another: one table for the whole
    # program, so the list's `.extend` is taken for `jax.numpy.extend` (safe side).
    src = ("def a():\n    m = jnp\n    return m.zeros(2)\n"
           "def get_observation(state):\n    m = []\n    m.extend([1.0])\n    return jnp.ones(1)\n")
    assert "jax.numpy.extend" in _policy_rejection(src)
