"""Our lean step function is xminigrid's own dynamics, and the default R its own reward."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from limen.training.evaluate import check
from limen.safety.program import Interface
from limen.core.task import load_task


@pytest.mark.parametrize("name", ["gridworld-easy", "gridworld-medium", "gridworld-hard"])
def test_step_matches_xminigrid_and_default_reward_matches_env_reward(name):
    task = load_task(name)
    env, params = task.simulator  # xminigrid's env with the task's ruleset
    reward = check(task, Interface(task.default_observation, task.default_reward)).compute_reward

    def run(key):
        k0, k1 = jax.random.split(key)
        state = task.reset(k0)
        ts = env.reset(params, k0).replace(state=state)

        def body(carry, k):
            state, ts = carry
            a = jax.random.randint(k, (), 0, 6)
            # Bias towards pick-up / put-down so goals actually happen.
            a = jnp.where(jax.random.uniform(jax.random.fold_in(k, 1)) < 0.3, 3 + (a % 2), a)
            ours = task.step(k, state, a)
            ts2 = env.step(params, ts, a)
            r = reward(state, a, ours.state)
            return (ours.state, ts2), (ours.state.grid, ts2.state.grid, ours.state.agent.position,
                                      ts2.state.agent.position, ours.state.agent.pocket,
                                      ts2.state.agent.pocket, ours.terminated, ts2.reward > 0,
                                      ours.done, ts2.last(), r, ts2.reward)
        _, out = jax.lax.scan(body, (state, ts), jax.random.split(k1, task.max_steps))
        return out

    out = jax.jit(jax.vmap(run))(jax.random.split(jax.random.key(1), 64))
    out = [np.asarray(o) for o in out]
    for ours, theirs in zip(out[0:10:2], out[1:10:2]):
        np.testing.assert_array_equal(ours, theirs)
    # Compare rewards only up to each episode's end (the reference env is not reset).
    alive = np.cumsum(out[9], axis=1) - out[9] == 0
    np.testing.assert_allclose(out[10][alive], out[11][alive], rtol=1e-6)
    assert out[6].any(), "random play should meet the goal at least once in 64 episodes"


@pytest.mark.parametrize("name", ["gridworld-easy", "gridworld-medium", "gridworld-hard"])
def test_the_builder_steps_the_gridworld_as_the_task_before_it(name):
    """Every state leaf of 3 resets and 20 random steps, against the fixture that the task
    made before it was rewritten on limen.authoring (tests/task_trace.py)."""
    import task_trace

    got = task_trace.trace(task_trace.make_task(name))
    assert task_trace.differences(name, got) == []
    flipped = {**got, "step/done": ~got["step/done"]}  # the comparison does see a change
    assert task_trace.differences(name, flipped) == ["step/done: 20 values differ"]
