"""Score one interface on one task: check it, train it, measure success.

This is the function the sandboxed worker runs for every candidate, and the one
``limen eval`` runs. Fitness is the task's trajectory-level success rate, mean over
seeds, never the evolved reward.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from limen.training import checkpoint
from limen.training.config import PPOConfig, config_for
from limen.training.plan import prefix_checkpoint
from limen.training.trainer import compile_trainer, make_trainer
from limen.safety.graphs import Contained, prestart_tracer, traced_interface
from limen.safety.program import Interface, Rejected, run_checks, trace_interface
from limen.core.results import EvalResult
from limen.core.task import Budget, Task, gate_passes


_TRANSITIONS: dict[int, tuple] = {}  # id(task) -> (task, transitions): one sample per worker


def sample_transitions(task: Task, envs: int = 8, steps: int = 24, seed: int = 0):
    """Real (state, action, next_state) triples from random-action rollouts."""

    def run(key):
        k_reset, k_roll = jax.random.split(key)
        state = task.reset(k_reset)

        def body(carry, key):
            state = carry
            k_act, k_step, k_reset = jax.random.split(key, 3)
            if task.discrete:
                action = jax.random.randint(k_act, (), 0, task.num_actions)
            else:
                action = jax.random.uniform(k_act, (task.action_dim,), minval=-1, maxval=1)
            out = task.step(k_step, state, action)
            nxt = jax.tree.map(lambda a, b: jnp.where(out.done, a, b), task.reset(k_reset),
                               out.state)
            return nxt, (state, action, out.state)
        _, traj = jax.lax.scan(body, state, jax.random.split(k_roll, steps))
        return traj

    traj = jax.jit(jax.vmap(run))(jax.random.split(jax.random.key(seed), envs))
    return jax.tree.map(lambda x: x.reshape((envs * steps,) + x.shape[2:]), traj)


def warm_job(task: str, progress=None, observe: str = "sim") -> dict:
    """A worker's warm-up: the task's sample states, which every candidate's check uses."""
    from limen.core.task import load_task
    from limen.training import cpu_linalg

    cpu_linalg.install()  # the worker's JAX work starts here (limen/training/cpu_linalg.py)
    t0 = time.perf_counter()
    t = load_task(task, observe)
    trans = _transitions(t)
    prestart_tracer(t, trans)  # where the worker keeps a spare (LIMEN_TRACER_SPARE=1)
    return {"seconds": time.perf_counter() - t0}


def check(task: Task, interface: Interface, gate: bool | None = None):
    """Every stage of the checks, as a candidate goes through them: traced in a walled
    process, the jit and finite stages on the graphs it sends back."""
    trans = _transitions(task)
    checked = traced_interface(task, interface, trans, gate)
    checked.notes += run_checks(checked, *trans)
    return checked


def _transitions(task: Task):
    if id(task) not in _TRANSITIONS:
        _TRANSITIONS[id(task)] = (task, sample_transitions(task))
    return _TRANSITIONS[id(task)][1]


def privileged_program(task: Task, transitions):
    """Robot mode: the task's sim default φ, checked, that only the critic reads (None in
    sim mode)."""
    if task.sense is None or not task.privileged_observation:
        return None
    return trace_interface(Interface(task.privileged_observation, task.default_reward),
                           task.constants, lambda: transitions)


def with_privileged(task: Task, checked, transitions):
    """What the trainer observes: φ, and in robot mode φ then the privileged observation
    (the task's sim default φ, on the full state) that only the critic reads; and the
    number of privileged values (0 in sim mode)."""
    if checked.privileged is not None:  # traced beside φ (limen/safety/graphs.py)
        critic, dim = checked.privileged
    else:
        privileged = privileged_program(task, transitions)
        if privileged is None:
            return checked.get_observation, 0
        critic, dim = privileged.get_observation, privileged.obs_dim
    actor = checked.get_observation

    def phi(state):
        return jnp.concatenate([actor(state), critic(state)])

    return phi, dim


def passes_cascade(point: dict, budget: Budget) -> bool:
    """Whether a checkpoint's metrics (lists over seeds) pass the budget's cascade gate:
    the seed mean of the curve it reads against its threshold."""
    return gate_passes(float(np.mean(point[budget.cascade_metric])), budget.cascade_metric,
                       budget.cascade_threshold)


def evaluate_interface(task: Task, interface: Interface, budget: Budget | None = None,
                       cfg: PPOConfig | None = None, seed: int = 0, progress=None,
                       policy_dir=None, go_on=None, checkpoint_dir=None) -> dict:
    """Check, then train all seeds through the cascade and, if it passes, the full budget.

    Returns an EvalResult (``to_json`` for the wire). A rejected or failed candidate is a
    result with ``ok`` False, its ``stage``, ``error`` and ``failure`` (``"rejected"`` by a check,
    ``"error"`` in compile or training); this function does not raise for them.
    ``cfg`` defaults to the task's PPO settings. With ``policy_dir``, the trained policy
    of the best seed is saved there (:mod:`limen.training.policy`) and ``policy`` names it.
    ``progress(stage=..., chunk=..., chunks=...)`` hears each stage and chunk as it starts,
    and each finished chunk again with ``point`` (steps, per-seed success, episode length
    and, where the task has one, error; seconds of training): a run stopped part-way has
    told its curve so far.
    ``go_on=(chunks, wants, seconds)``: where the full budget passed and ``wants(out)``,
    the same runners train ``chunks`` chunks more (for a constant learning rate, that is
    a longer training on the same seeds) while the whole job stays within ``seconds``;
    ``continued`` tells it (:func:`continue_training`). Before going on it tells
    ``progress(stage="trained", result=out)``: a job stopped while it goes on keeps its 1x.
    ``checkpoint_dir``: the learner is saved there after every chunk that goes on
    (:mod:`limen.training.checkpoint`), and a checkpoint of this same training found there
    is taken up: its chunks are not trained again, and ``resumed`` says from where.
    """
    budget = budget or task.budget
    cfg = cfg or config_for(task)
    say = progress or (lambda **kw: None)
    t0 = time.perf_counter()
    out = EvalResult.fresh()
    built = _check_and_compile(task, interface, budget, cfg, seed, say, out, t0)
    if built is None:  # rejected, contained or broken: ``out`` says which
        return out
    checked, trainer, advance, runner = built
    out.notes = list(checked.notes)
    tag = checkpoint.fingerprint(task.name, task.observe, interface.observation,
                                 interface.reward, budget._asdict(), asdict(cfg), seed)
    runner = _train(trainer, advance, runner, budget, tag, checkpoint_dir, say, out)
    _finish(task, interface, checked, runner, cfg, policy_dir, out)
    out.time("total_s", time.perf_counter() - t0)
    if go_on is not None and out.ok and out.stage == "full" and go_on[1](out):
        say(stage="trained", result=out.to_json())  # kept should the job be stopped now
        trained_chunks = len(out.curves) - (out.resumed or {}).get("chunk", 0)
        out.continued = continue_training(advance, runner, trainer.steps_per_chunk,
                                          len(out.curves), go_on[0], say,
                                          t0 + go_on[2] - time.perf_counter(),
                                          out.timings["run_s"] / max(1, trained_chunks)
                                          ).to_json()
        out.time("total_s", time.perf_counter() - t0)
    return out


def _check_and_compile(task: Task, interface: Interface, budget: Budget, cfg: PPOConfig,
                       seed: int, say, out: EvalResult, t0: float):
    """Trace and check the candidate, and compile its trainer beside the jit/finite checks:
    ``(checked, trainer, advance, runner)``, or None with the failure in ``out``."""
    say(stage="check")
    stage = "check"
    try:
        if (why := budget.gate_error(task)) is not None:
            raise ValueError(why)
        trans = _transitions(task)
        checked = traced_interface(task, interface, trans)
        out.obs_dim, out.reward_nodes = checked.obs_dim, checked.reward_nodes
        # The jit/finite checks compile beside the trainer: XLA compiles off the GIL.
        with ThreadPoolExecutor(1) as pool:
            checks = pool.submit(run_checks, checked, *trans)
            out.time("check_s", time.perf_counter() - t0)
            stage = "compile"
            say(stage="compile")
            phi, privileged_dim = with_privileged(task, checked, trans)
            trainer = make_trainer(task, phi, checked.compute_reward, checked.obs_dim,
                                   budget, cfg, privileged_dim)
            keys = jax.random.split(jax.random.key(seed), budget.seeds)
            try:
                _, advance, runner, compile_s = compile_trainer(trainer, keys)
            except Exception:
                checks.result()  # a check failure explains a compile failure better
                raise
            stage = "check"
            checked.notes += checks.result()
    except Rejected as e:
        out.stage, out.error, out.obs_dim, out.failure = e.stage, e.message, None, "rejected"
        out.time("check_s", time.perf_counter() - t0)
        return None
    except Contained as e:  # its tracing process was stopped at a limit
        out.stage, out.error, out.obs_dim, out.failure = "sandbox", e.error, None, e.kind
        out.time("check_s", time.perf_counter() - t0)
        return None
    except Exception as e:
        out.stage, out.error, out.failure = stage, f"{type(e).__name__}: {e}", "error"
        out.trace = traceback.format_exc(limit=6)[-4000:]
        out.time("total_s", time.perf_counter() - t0)
        return None
    out.time("compile_s", compile_s)
    return checked, trainer, advance, runner


def _train(trainer, advance, runner, budget: Budget, tag: str, checkpoint_dir, say,
           out: EvalResult):
    """The cascade's chunks, then (if it passes) the full budget's, saved after each chunk
    where ``checkpoint_dir`` is given and taken up from it; the runner as it ends. A
    candidate that breaks training is a result in ``out``, not a crash."""
    stage = "cascade"
    try:
        start, runner, done_s = _take_up(checkpoint_dir, tag, runner, trainer.chunks, out)
        job_t0 = time.perf_counter()
        run_t0 = job_t0 - done_s  # the curve's seconds of training go on from the checkpoint's
        per_seed = (np.asarray(out.curves[-1]["eval_success"]) if start
                    else np.zeros(budget.seeds))
        for chunk in range(start, trainer.chunks):
            stage = "cascade" if chunk < trainer.cascade_chunks else "full"
            runner, m = _chunk(advance, runner, trainer.steps_per_chunk, chunk, trainer.chunks,
                               stage, say, run_t0)
            out.curves.append(m)
            per_seed = np.asarray(m["eval_success"])
            if chunk + 1 == trainer.cascade_chunks and trainer.cascade_chunks < trainer.chunks:
                if not passes_cascade(m, budget):
                    _scored(out, "cascade", per_seed, passed=False)
                    break
            if checkpoint_dir is not None:
                checkpoint.save(checkpoint_dir, tag, runner, chunk + 1, out.curves,
                                time.perf_counter() - run_t0)
        else:
            _scored(out, "full", per_seed, passed=True)
        out.time("run_s", time.perf_counter() - job_t0)  # this job's (resumed: the rest)
        out.steps_per_seed = out.curves[-1]["steps"]
    except Exception as e:
        out.ok, out.stage, out.failure = False, stage, "error"
        out.error, out.trace = f"{type(e).__name__}: {e}", traceback.format_exc(limit=6)[-4000:]
    return runner


def _scored(out: EvalResult, stage: str, per_seed, passed: bool) -> None:
    out.ok, out.stage, out.passed_cascade = True, stage, passed
    out.fitness, out.per_seed = float(per_seed.mean()), per_seed.tolist()


def _finish(task: Task, interface: Interface, checked, runner, cfg: PPOConfig, policy_dir,
            out: EvalResult) -> None:
    """The trained policy kept where asked, and notes on what training replaced."""
    if policy_dir is not None and out.ok and cfg.network != "mlp":
        out.note(f"policy not saved: a {cfg.network} policy cannot be exported "
                 "(the NumPy runner and the ROS nodes run MLP policies)")
    elif policy_dir is not None and out.ok:
        out.policy = str(save_best_policy(policy_dir, task, interface, checked, runner, out,
                                          cfg))
    last = out.curves[-1] if out.curves else {}
    if last and max(last.get("nonfinite_obs", [0])) > 0:
        out.note("get_observation gave NaN/inf during training (replaced by 0)")
    if last and max(last.get("nonfinite_reward", [0])) > 0:
        out.note("compute_reward gave NaN/inf during training (replaced by 0)")


def _take_up(directory, tag: str, runner, chunks: int, out: EvalResult):
    """``(chunks done, runner, seconds trained)`` from the checkpoint in ``directory`` of
    the training ``tag``, its curve put in ``out``; ``(0, runner, 0.0)`` where there is
    none to take up (a note says why, where one was there but not used)."""
    if directory is None:
        return 0, runner, 0.0
    saved, why = checkpoint.load(directory, tag)
    if saved is not None and not 0 < saved.chunk <= chunks:
        saved, why = None, f"it is at chunk {saved.chunk} of {chunks}"
    if saved is not None:
        try:
            runner = checkpoint.restore(runner, saved.arrays)
        except ValueError as e:
            saved, why = None, str(e)
    if saved is None:
        if why:
            out.note(f"checkpoint not taken up: {why}; trained from the start")
        return 0, runner, 0.0
    out.curves = saved.curves
    out.resumed = {"chunk": saved.chunk, "chunks": chunks, "run_s": saved.run_s}
    out.note(f"training taken up at chunk {saved.chunk} of {chunks} from its checkpoint: "
             "the learner as saved, every environment on a fresh episode")
    return saved.chunk, runner, saved.run_s


def _chunk(advance, runner, steps_per_chunk: int, chunk: int, chunks: int, stage: str, say,
           run_t0: float):
    """Train one chunk, evaluate, and tell it: the runner and the checkpoint's metrics."""
    say(stage=stage, chunk=chunk + 1, chunks=chunks)
    runner, m = advance(runner)
    m = {k: np.asarray(v).tolist() for k, v in m.items()}
    m["steps"] = (chunk + 1) * steps_per_chunk
    point = {"steps": m["steps"], "success": m["eval_success"], "length": m["eval_length"],
             "run_s": time.perf_counter() - run_t0}
    if "eval_error" in m:
        point["error"] = m["eval_error"]
    say(stage=stage, chunk=chunk + 1, chunks=chunks, point=point)
    return runner, m


def continue_training(advance, runner, steps_per_chunk: int, done: int, more: int, say,
                      seconds: float, chunk_s: float = 0.0) -> EvalResult:
    """Train a finished run's runners ``more`` chunks on: a result like a training's
    (``ok``, ``fitness``, ``per_seed``, ``steps_per_seed``, ``curves`` of the new chunks).
    It stops rather than start a chunk it has no time left for (the estimate: the slowest
    chunk so far, or ``chunk_s``): the caller keeps the training it has and can run the
    longer one on its own. A chunk far slower than the estimate can still pass the job's
    limit: the sandbox then stops the job, and the caller falls back on the training it
    was told before going on (``progress(stage="trained")``)."""
    t0, curves, slowest = time.perf_counter(), [], chunk_s
    try:
        for chunk in range(done, done + more):
            left = seconds - (time.perf_counter() - t0)
            if slowest * 1.5 > left or left <= 0:
                return EvalResult(ok=False, stage="longer", curves=curves,
                                  error=f"stopped after {chunk} of {done + more} chunks: "
                                        f"{max(left, 0):.0f} s left of the job's time limit")
            start = time.perf_counter()
            runner, m = _chunk(advance, runner, steps_per_chunk, chunk, done + more, "longer",
                               say, t0)
            slowest = max(slowest, time.perf_counter() - start)
            curves.append(m)
    except Exception as e:
        return EvalResult(ok=False, stage="longer", curves=curves,
                          error=f"{type(e).__name__}: {e}")
    per_seed = [float(x) for x in curves[-1]["eval_success"]]
    return EvalResult(ok=True, stage="full", fitness=sum(per_seed) / len(per_seed),
                      per_seed=per_seed, steps_per_seed=curves[-1]["steps"], curves=curves,
                      timings={"run_s": time.perf_counter() - t0})


def read_at_budget(result: EvalResult, shorter: Budget, longer: Budget,
                   cfg: PPOConfig) -> EvalResult:
    """``result.at_budget`` of a ``longer`` re-training: its checkpoint that is exactly
    a whole ``shorter`` training on the same seeds (``plan.prefix_checkpoint``), so one run
    tells 1x from Fx without the seed-to-seed spread of two; else a note says why not."""
    c = prefix_checkpoint(shorter, longer, cfg)
    if c is None or c > len(result.curves):
        result.note("no checkpoint of this re-training is a training at the budget (the "
                    "learning rate anneals over the whole run, or the chunks differ in size)")
        return result
    point = result.curves[c - 1]
    per_seed = [float(x) for x in point["eval_success"]]
    result.at_budget = {"checkpoint": c, "steps": point["steps"], "per_seed": per_seed,
                           "fitness": sum(per_seed) / len(per_seed)}
    return result


def save_best_policy(directory, task: Task, interface: Interface, checked, runner,
                     out: EvalResult, cfg: PPOConfig):
    """Save the parameters of the seed with the best final success, and the interface."""
    from limen.training.policy import save_policy
    from limen.safety.program import exported

    best = int(np.argmax(out.per_seed)) if out.per_seed else 0
    pick = lambda tree: jax.tree.map(lambda x: np.asarray(x[best]), tree)  # noqa: E731
    params = pick(runner.params)
    norm = cfg.normalize_obs if cfg.normalize_obs is not None else not task.discrete
    # the actor's share of the statistics: in robot mode the critic's inputs follow φ's
    stats = [x[:checked.obs_dim] for x in pick(runner.obs_stats)[:2]] if norm else None
    text = exported(interface, f"interface the policy was trained with (task {task.name})",
                    task.constants)
    config = {**asdict(cfg), "discrete": task.discrete, "task": task.name, "seed_index": best,
              "success": out.per_seed[best] if out.per_seed else None,
              "observe": task.observe}  # limen transfer reads it back
    return save_policy(directory, params, obs_dim=checked.obs_dim,
                       action_dim=task.action_dim or task.num_actions, config=config,
                       obs_norm=stats, interface_source=text)
