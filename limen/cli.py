"""``limen``: evolve interfaces, score one interface, show a run, list and check tasks."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import sys
from pathlib import Path

from limen.cli_tasks import add_task_parsers
from limen.safety import wall

BUDGET_FLAGS = ("cascade_steps", "full_steps", "cascade_threshold", "seeds", "num_envs",
                "num_steps", "eval_episodes", "chunks", "cascade_metric")
_BUDGET_KIND = {"cascade_threshold": float, "cascade_metric": str}
# The commands that may run a task's JAX code in this process: they install the CPU
# lowerings first (limen/training/cpu_linalg.py says why and where).
JAX_COMMANDS = ("evolve", "ablate", "eval", "score", "check-task")
WALLED_COMMANDS = ("evolve", "ablate", "eval", "transfer")  # they trace candidates


def _existing(kind: str, test=Path.is_file):
    """An argparse type for a path that must be there: a typo is an error at parse time,
    before JAX or the task loads (seconds), and a missing --reward is one, not a traceback."""
    def check(value: str) -> str:
        if not test(Path(value)):
            raise argparse.ArgumentTypeError(f"{kind} not found: {value}")
        return value
    return check


def _add_budget_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("budget (defaults: the task's own)")
    for name in BUDGET_FLAGS:
        g.add_argument("--" + name.replace("_", "-"), type=_BUDGET_KIND.get(name, int),
                       default=None)


@contextlib.contextmanager
def _stdout_holds_json_only():
    """--json: stdout carries the JSON alone, for jq and scripts. Anything else written there
    (mujoco_mjx's 'Failed to import warp' at import, a C extension, the sandbox's worker
    process) goes to stderr: file descriptor 1 itself is moved, not only sys.stdout."""
    out = sys.stdout
    try:
        fd, err = out.fileno(), sys.stderr.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):  # captured (pytest's capsys)
        fd = None
    if fd is not None:
        out.flush()
        saved = os.dup(fd)
        os.dup2(err, fd)
        out = os.fdopen(saved, "w")
    sys.stdout, before = sys.stderr, sys.stdout
    try:
        yield out
    finally:
        sys.stdout = before
        out.flush()
        if fd is not None:
            sys.stderr.flush()
            os.dup2(saved, fd)
            out.close()


def _add_ppo_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ppo", default=None, metavar="PRESET",
                   help="a trainer preset of the task: 'paper' is the reference's inner loop "
                        "(recurrent PPO, 8192 envs on the gridworlds; Brax's PPO settings on "
                        "MuJoCo); default: LIMEN's own trainer")


def _budget_overrides(args) -> dict:
    from limen.task import cascade_metric_error

    metric = getattr(args, "cascade_metric", None)
    if metric is not None and (why := cascade_metric_error(metric, "--cascade-metric")):
        raise ValueError(why)
    return {k: getattr(args, k) for k in BUDGET_FLAGS if getattr(args, k) is not None}


def _trainer_preset(task_name: str, name: str | None) -> tuple[dict, dict]:
    """The (PPO, budget) overrides of ``--ppo NAME`` (none without it); ValueError if the
    task has no such preset."""
    if not name:
        return {}, {}
    from limen.training.config import preset_overrides
    from limen.task import load_task
    return preset_overrides(load_task(task_name), name)


def _leave_accelerator_to_worker() -> None:
    """This process only reads code and keeps records; the sandboxed worker trains and
    must get the accelerator (and its memory) to itself."""
    import jax
    jax.config.update("jax_platforms", "cpu")


def _stop_on_signals() -> None:
    """Stop on SIGTERM as on Ctrl-C: workers closed, finished candidates kept, exit 130.
    `kill`, systemd and launch files stop a run with SIGTERM, and a background job of a
    non-interactive shell ignores SIGINT, so SIGTERM is often the only graceful stop."""
    from limen import stop
    stop.on_signals(signal.SIGINT, signal.SIGTERM)


def cmd_evolve(args) -> int:
    from rich.console import Console

    _leave_accelerator_to_worker()

    from limen.report.display import Progress
    from limen.evolution.evolve import Evolution
    from limen.evolution.record import trained_default
    from limen.evolution.store import RunStore

    console = Console()
    store = RunStore(args.out)
    if store.exists() and not args.resume:
        console.print(f"[red]{args.out} already holds a run[/]: pass --resume to continue it, "
                      "or choose another --out")
        return 2
    try:
        settings = _evolve_settings(args, store)
        evo = Evolution(settings, store)
    except ValueError as e:  # a bad setting, a missing key: before anything runs
        console.print(f"[red]error:[/] {e}")
        return 2
    progress = Progress(settings.iterations + 1, console)
    evo.emit = progress
    _stop_on_signals()
    try:
        best = evo.run()
    except (ValueError, KeyboardInterrupt) as e:
        progress.close()
        if isinstance(e, KeyboardInterrupt):
            console.print("stopped; finished candidates are saved: rerun with --resume")
            return 130
        console.print(f"[red]error:[/] {e}")
        return 2
    progress.close()
    if evo.stopped:
        console.print(f"[yellow]{evo.stopped}[/]")
    if evo.cost():
        console.print(f"LLM cost ${evo.cost():.4f}")
    if best is None:
        console.print("[red]no candidate trained successfully[/]")
        return 1
    default = trained_default(evo.records)
    base = f" (default interface {default['fitness']:.3f})" if default else ""
    console.print(f"[bold]best success {best['fitness']:.3f}[/] by {best['id']}{base}; "
                  f"exported to {store.root / 'best_interface.py'}")
    return 0


def _evolve_settings(args, store):
    """The run's Settings: those it was started with (``--resume``; where it runs and how
    long may change), else the flags'. ValueError for a bad one."""
    from limen.evolution.evolve import Settings

    if args.resume and store.exists():
        settings = Settings.of_run(store)
        if args.iterations is not None:
            settings.iterations = args.iterations
        if args.max_cost is not None:
            settings.max_cost = args.max_cost
        # Where it runs may change between sessions (another machine, more GPUs).
        if args.devices is not None:
            settings.devices = [d for d in args.devices.split(",") if d]
        if args.workers is not None:
            settings.workers = args.workers
        if args.workers_per_device is not None:
            settings.workers_per_device = args.workers_per_device
        if args.batch is not None:
            settings.batch = args.batch
        if args.save_policies:  # from here on; earlier candidates' policies are not kept
            settings.save_policies = True
        if args.ppo and settings.ppo.get("preset") != args.ppo:
            raise ValueError(f"--ppo {args.ppo}: a resumed run keeps the trainer it started "
                             "with")
        if args.observe is not None and args.observe != settings.observe:
            raise ValueError(f"--observe {args.observe}: a resumed run keeps its mode "
                             f"({settings.observe})")
        return settings
    iterations = 10 if args.iterations is None else args.iterations
    if args.iid is not None:
        iterations = args.iid
    ppo, preset_budget = _trainer_preset(args.task, args.ppo)
    return Settings(task=args.task, mutator=args.mutator, iterations=iterations,
                    seed=args.seed, budget={**preset_budget, **_budget_overrides(args)},
                    ppo=ppo,
                    seconds=args.seconds, memory_mb=args.memory_mb,
                    evolve=args.evolve, iid=args.iid is not None,
                    max_cost=args.max_cost,
                    max_mutator_failures=args.max_mutator_failures,
                    llm=_llm_settings(args), prompts=args.prompts,
                    prices=args.prices, replay=args.replay, workers=args.workers or 1,
                    devices=[d for d in (args.devices or "").split(",") if d],
                    workers_per_device=args.workers_per_device,
                    fitness=args.fitness, observe=args.observe or "sim",
                    batch=args.batch or 0, save_policies=args.save_policies,
                    seed_from=args.seed_from, seed_n=args.seed_n)


def _add_observe_flag(p: argparse.ArgumentParser):
    p.add_argument("--observe", default=None, choices=("sim", "robot"),
                   help="what φ reads: sim (the default), the whole simulator state (the paper's); robot, "
                        "only the task's sensors, with their noise (deployable; the reward "
                        "still reads everything, the critic gets the privileged state)")


def _add_llm_flags(p: argparse.ArgumentParser):
    from limen.mutators.clients import DEFAULT_MODELS

    g = p.add_argument_group("LLM mutators")
    g.add_argument("--model", default=None,
                   help=f"default for anthropic: {DEFAULT_MODELS['anthropic']}; checked "
                        f"against the endpoint's model list before the run starts")
    g.add_argument("--base-url", default=None, help="API endpoint (vLLM, Ollama, OpenRouter ...)")
    g.add_argument("--api-key-env", default=None, help="variable holding the key")
    g.add_argument("--llm-timeout", type=float, default=None, help="seconds per attempt (120)")
    g.add_argument("--llm-retries", type=int, default=None, help="retries on 429/5xx (4)")
    g.add_argument("--max-tokens", type=int, default=None, help="reply limit, thinking included (anthropic 16000, openai 4096)")
    g.add_argument("--temperature", type=float, default=None, help="sampling temperature (the model's default)")
    g.add_argument("--prompts", default=None, help="directory overriding limen/prompts/*.md")
    g.add_argument("--prices", default=None, help="price table overriding the built-in one")
    return g


def _llm_settings(args) -> dict:
    keys = {"model": args.model, "base_url": args.base_url, "api_key_env": args.api_key_env,
            "timeout": args.llm_timeout, "max_retries": args.llm_retries,
            "max_tokens": args.max_tokens, "temperature": args.temperature}
    return {k: v for k, v in keys.items() if v is not None}


def cmd_prompt(args) -> int:
    """Print the prompt the loop would send next (no model is called)."""
    _leave_accelerator_to_worker()
    from limen.evolution.evolve import Evolution, Settings
    from limen.evolution.record import is_elite
    from limen.mutators import prompt
    from limen.evolution.store import RunStore

    store = RunStore(args.run)
    if not store.exists():
        print(f"error: no run at {args.run}", file=sys.stderr)
        return 2
    s = Settings.of_run(store, mutator="offline")
    evo = Evolution(s, store)  # its worker starts only when a job runs: never, here
    evo.records = store.load()
    for r in evo.records:
        if is_elite(r):
            evo.archive.add(r)
    it = args.iteration if args.iteration is not None else \
        max((r["iteration"] for r in evo.records), default=0) + 1
    ctx = evo.context(it)
    system, user = prompt.build(ctx, prompt.Templates(args.prompts or s.prompts), s.evolve,
                                s.iid)
    print(f"=== system ===\n{system}\n\n=== user (iteration {it}, parent "
          f"{ctx.parent['id']}) ===\n{user}")
    return 0


FRESH_SEEDS = 1000  # --longer trains on key(seed + this): seeds no run of seed < 1000 used


def _print_chunks(**event) -> None:
    """A line per finished chunk, flushed: a long or killed eval shows its curve so far
    (with --json, sys.stdout is stderr here)."""
    from limen.report.display import chunk_line

    if (line := chunk_line(event)) is not None:
        print(line, flush=True)


def cmd_eval(args) -> int:
    path = Path(args.interface)
    from limen.training.evaluate import evaluate_interface, read_at_budget
    from limen.training.hacking import annotate, describe
    from limen.training.config import config_for
    from limen.safety.program import Interface
    from limen.task import load_task

    if not args.no_sandbox:
        _leave_accelerator_to_worker()
    try:
        task = load_task(args.task, args.observe or "sim")
        ppo, preset_budget = _trainer_preset(args.task, args.ppo)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        overrides, seed = {**preset_budget, **_budget_overrides(args)}, args.seed
        budget = task.budget._replace(**overrides)
        if why := budget.gate_error(task):
            raise ValueError(why)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    text = path.read_text()
    reward = Path(args.reward).read_text() if args.reward else text
    if args.longer is not None:
        if args.longer <= 0:
            print("error: --longer needs a factor above 0", file=sys.stderr)
            return 2
        budget_1x = budget
        budget, seed = budget.longer(args.longer), args.seed + FRESH_SEEDS
        overrides = budget._asdict()
        print(f"re-training at {args.longer:g}x the budget ({budget.full_steps:,} steps per "
              f"seed) on fresh seeds: jax.random.split(jax.random.key({seed}), "
              f"{budget.seeds}) (the run's were key({args.seed}))",
              flush=True)  # with --json, sys.stdout is stderr here (main)
    if args.transfer is not None and task.native is None:
        print(f"error: --transfer: task {task.name} has no native simulator", file=sys.stderr)
        return 2
    if args.transfer is not None and args.transfer < 1:
        print("error: --transfer needs at least 1 episode", file=sys.stderr)
        return 2
    policy_dir = str(Path(args.policy).resolve()) if args.policy else None
    if args.transfer is not None and policy_dir is None:  # the rollouts need the policy
        import tempfile
        policy_dir = tempfile.mkdtemp(prefix="limen-transfer-")
    cfg = config_for(task, **ppo)
    checkpoint_dir = str(Path(args.checkpoint).resolve()) if args.checkpoint else None
    if not args.no_sandbox:
        from limen.safety.sandbox import Limits, Worker
        from limen.task import worker_env

        with Worker(Limits(args.seconds, args.memory_mb), env=worker_env(task)) as w:
            out = w.run("limen.evolution.evolve:evaluate_job",
                        {"task": args.task, "observation": text, "reward": reward,
                         "budget": overrides, "ppo": ppo, "seed": seed,
                         "policy_dir": policy_dir, "observe": args.observe or "sim",
                         "checkpoint_dir": checkpoint_dir},
                        on_progress=_print_chunks)
            if out.ok and args.transfer is not None and out.value.get("policy"):
                moved = w.run("limen.robot.transfer:transfer_job",
                              {"task": args.task, "observation": text, "reward": reward,
                               "policy_dir": out.value["policy"], "episodes": args.transfer,
                               "observe": args.observe or "sim"})
                out.value["transfer"] = moved.value if moved.ok else {
                    "ok": False, "error": moved.error}
        if not out.ok:
            print(f"error: training failed in the sandbox ({out.kind}): {out.error}",
                  file=sys.stderr)
            return 3
        result = out.value
    else:
        result = evaluate_interface(task, Interface(text, reward), budget, cfg, seed=seed,
                                    policy_dir=policy_dir, progress=_print_chunks,
                                    checkpoint_dir=checkpoint_dir)
        if args.transfer is not None and result.get("policy"):
            from limen.robot.policy import load_policy
            from limen.robot.transfer import transfer
            result["transfer"] = transfer(task, Interface(text, reward),
                                          load_policy(result["policy"]), args.transfer)
    annotate(result)
    moved = result.get("transfer")
    if args.policy and moved and "success" in moved:  # kept with the bundle, as limen transfer does
        from limen.robot.transfer import keep

        keep(args.policy, moved, task.name,
             max(result["per_seed"]) if result.get("per_seed") else None)
    if args.longer is not None and result["ok"]:
        read_at_budget(result, budget_1x, budget, cfg)
    if args.json:
        print(json.dumps(result), file=args.json_out, flush=True)
    if not result["ok"]:
        rejected = result.get("failure") == "rejected"
        what = "rejected" if rejected else "training failed"
        print(f"error: interface {what} at stage '{result['stage']}': {result['error']}",
              file=sys.stderr)
        return 2 if rejected else 3
    if not args.json:
        seeds = ", ".join(f"{s:.3f}" for s in result["per_seed"])
        t = result["timings"]
        print(f"{task.name}: success {result['fitness']:.3f} (per seed {seeds}) after "
              f"{result['steps_per_seed']} steps per seed, stage {result['stage']}; "
              f"obs dim {result['obs_dim']}, reward nodes {result['reward_nodes']}; "
              f"compile {t.get('compile_s', 0):.1f}s, run {t.get('run_s', 0):.1f}s")
        for note in result["notes"]:
            print(f"note: {note}")
        if result.get("policy"):
            print(f"policy of the best seed saved to {result['policy']} (interface.py, "
                  "policy.npz, policy.json: the bundle the phi node's policy parameter takes)")
        hacked = describe(result.get("hacking"))
        if hacked:
            print(f"warning: possible reward hacking: {hacked}")
        if moved := result.get("transfer"):
            from limen.robot import transfer
            best = max(result["per_seed"]) if result["per_seed"] else None
            print(transfer.describe(moved, best) if "success" in moved else
                  f"error: the transfer rollouts failed: {moved.get('error')}")
        if at := result.get("at_budget"):
            seeds = ", ".join(f"{s:.3f}" for s in at["per_seed"])
            print(f"at the budget ({at['steps']:,} steps per seed, checkpoint "
                  f"{at['checkpoint']}, the same seeds): success {at['fitness']:.3f} "
                  f"(per seed {seeds})")
    return 0


def cmd_transfer(args) -> int:
    """Native-MuJoCo transfer of a policy trained elsewhere (a GPU's bundle, here on the
    CPU): the bundle's interface and policy, in the mode it was trained in."""
    from limen.robot.policy import load_policy
    from limen.safety.sandbox import Limits, Worker
    from limen.task import load_task, worker_env

    try:
        policy = load_policy(args.policy)
        if policy.interface_source is None:
            raise ValueError(f"{args.policy} holds no interface.py: transfer needs the "
                             "interface the policy was trained with")
        task_name = args.task or policy.config.get("task")
        if not task_name:
            raise ValueError(f"{args.policy} names no task: pass --task")
        trained = policy.config.get("observe")  # bundles before robot mode name none: sim
        observe = args.observe or trained or "sim"
        if trained and observe != trained:
            raise ValueError(f"{args.policy} was trained in {trained} mode: its φ reads "
                             f"what {trained} mode gives, so it cannot roll in {observe} mode")
        task = load_task(task_name, observe)
        if task.native is None:
            raise ValueError(f"task {task.name} has no native simulator")
        if args.episodes < 1:
            raise ValueError("--episodes needs at least 1")
    except (OSError, ValueError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    text = policy.interface_source
    with Worker(Limits(3600.0, 8192), env=worker_env(task)) as w:  # the interface is untrusted
        out = w.run("limen.robot.transfer:transfer_job",
                    {"task": task_name, "observation": text, "reward": text,
                     "policy_dir": str(Path(args.policy).resolve()), "episodes": args.episodes,
                     "observe": observe, "first_seed": args.first_seed})
    if not out.ok:
        print(f"error: the transfer rollouts failed ({out.kind}): {out.error}", file=sys.stderr)
        return 3
    from limen.robot import transfer

    result = transfer.keep(args.policy, out.value, task_name, policy.config.get("success"))
    if args.json:
        print(json.dumps(result), file=args.json_out, flush=True)
    else:
        print(transfer.describe(result, result["mjx_success"]))
    return 0


def cmd_show(args) -> int:
    from rich.console import Console

    from limen.report.display import archive_table, candidates_table, hacking_lines
    from limen.evolution.record import total_cost
    from limen.evolution.store import load_run

    try:
        run = load_run(args.run)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    records, archive, settings = run["records"], run["archive"], run["settings"]
    console = Console(width=max(Console().width, 140))
    console.print(f"run {args.run}: task {settings['task']}, mutator {settings['mutator']}, "
                  f"{len(records)} candidates")
    console.print(candidates_table(records))
    console.print(archive_table(archive))
    stats = archive.stats()
    console.print(f"elites {stats['elites']}/{stats['cells']}, best {stats['best']}, "
                  f"QD score {stats['qd_score']:.3f}")
    for line in hacking_lines(records):
        console.print(f"[yellow]success collapsed[/] {line}", highlight=False)
    cost = total_cost(records)
    if cost:
        console.print(f"LLM cost ${cost:.4f}")
    return 0


def cmd_ablate(args) -> int:
    from rich.console import Console

    _leave_accelerator_to_worker()
    from limen.evolution.ablate import Ablation
    from limen.report.display import Progress
    from limen.evolution.evolve import Settings

    console = Console()
    try:
        if args.resume:
            ablation = Ablation(args.out)
        else:
            ppo, preset_budget = _trainer_preset(args.task, args.ppo)
            settings = Settings(task=args.task, mutator=args.mutator, iterations=args.iterations,
                                seed=args.seed, ppo=ppo,
                                budget={**preset_budget, **_budget_overrides(args)},
                                seconds=args.seconds, memory_mb=args.memory_mb,
                                max_cost=args.max_cost, llm=_llm_settings(args),
                                prompts=args.prompts, prices=args.prices, workers=args.workers,
                                devices=[d for d in (args.devices or "").split(",") if d],
                                workers_per_device=args.workers_per_device,
                                fitness=args.fitness)
            ablation = Ablation(args.out, settings, args.configs.split(","), args.iid,
                                args.retrain_seeds)
            if ablation.exists():
                console.print(f"[red]{args.out} already holds an ablation[/]: pass --resume "
                              "to continue it, or choose another --out")
                return 2
    except ValueError as e:
        console.print(f"[red]error:[/] {e}")
        return 2

    def progress(config, settings):
        console.print(f"[bold]== {config}[/] ({ablation.folder / config})")
        return Progress(settings.iterations + 1, console)

    _stop_on_signals()
    try:
        data = ablation.run(on_event_for=progress,
                            say=lambda line: console.print(line, highlight=False))
    except KeyboardInterrupt:
        console.print("stopped; finished work is saved: rerun with --resume")
        return 130
    except ValueError as e:
        console.print(f"[red]error:[/] {e}")
        return 2
    print((ablation.folder / "ablation.md").read_text())
    console.print(f"wrote {ablation.folder / 'ablation.json'}, ablation.md, ablation.png; "
                  f"limen report {ablation.folder} shows it")
    return 0 if any(r["mean"] is not None for r in data["rows"]) else 1


def cmd_report(args) -> int:
    """One self-contained HTML page for runs (and ablation folders)."""
    from limen.report.page import write_report

    out = Path(args.out) if args.out else Path(args.runs[0]) / "report.html"
    try:
        path = write_report(args.runs, out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def cmd_score(args) -> int:
    """Re-score a recorded trajectory (a rosbag2 bag from the ROS bridge) offline."""
    from limen.robot.phi import score

    out = score(args.bag, args.interface, args.task)
    if args.json:
        print(json.dumps(out), file=args.json_out, flush=True)
    else:
        print(f"{out['bag']}: {out['task']} candidate {out['candidate']}, {out['steps']} steps; "
              f"success {out['success']} (recorded {out['recorded_success']}); "
              f"obs max |diff| {out['obs_max_abs_diff']:.2e}, reward max |diff| "
              f"{out['reward_max_abs_diff']:.2e}; {'match' if out['match'] else 'MISMATCH'}")
    return 0 if out["match"] else 1


def _add_score_parser(sub) -> None:
    c = sub.add_parser("score", help="recompute φ, R and success from a recorded bag")
    c.add_argument("bag", type=_existing("bag", Path.exists),
                   help="rosbag2 directory written by the limen_ros sim node")
    c.add_argument("--interface", required=True, type=_existing("interface file"),
                   help="exported interface .py")
    c.add_argument("--task", default=None, help="default: the task named in the bag")
    c.add_argument("--json", action="store_true")
    c.set_defaults(fn=cmd_score)


def main(argv=None) -> int:

    p = argparse.ArgumentParser(prog="limen", description=__doc__)
    p.add_argument("--unsafe-no-sandbox", action="store_true",
                   help="trace candidates in an ordinary child process where bubblewrap "
                        "cannot wall them in (limen/safety/wall.py); never on a shared machine")
    sub = p.add_subparsers(dest="cmd", required=True)

    e = sub.add_parser("evolve", help="run an evolution")
    e.add_argument("--task", default="gridworld-easy")
    e.add_argument("--iterations", type=int, default=None, help="mutations after the default (10)")
    e.add_argument("--mutator", default="offline",
                   choices=("offline", "anthropic", "openai", "replay"),
                   help="offline needs no key; anthropic reads ANTHROPIC_API_KEY, openai "
                        "OPENAI_API_KEY; replay re-runs the replies recorded in --replay")
    e.add_argument("--out", required=True, help="run directory")
    e.add_argument("--resume", action="store_true", help="continue the run in --out")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--seconds", type=float, default=900.0, help="time limit per candidate")
    e.add_argument("--memory-mb", type=int, default=8192, help="memory limit per candidate")
    e.add_argument("--workers", type=int, default=None,
                   help="candidates evaluated at once, each in its own sandboxed worker (1)")
    e.add_argument("--devices", default=None, metavar="0,1,...",
                   help="GPU ids: --workers-per-device workers pinned to each "
                        "(CUDA_VISIBLE_DEVICES)")
    e.add_argument("--workers-per-device", type=int, default=None, metavar="K",
                   help="with --devices: K workers share each GPU, so some compile while "
                        "others train (default: the task's, 8 for gridworlds, 2 for MuJoCo)")
    e.add_argument("--batch", type=int, default=None, metavar="G",
                   help="train the offline mutator's genomes G at a time in one graph, as data "
                        "for a trainer compiled once per task (no compile per candidate); "
                        "other candidates (the default, an LLM's) beside it as usual")
    e.add_argument("--seed-from", default=None, metavar="RUN",
                   help="open the run with the best candidates of the run in RUN (same task): "
                        "a sim-mode run's genomes carried onto the sensors with --observe "
                        "robot, by the task's offline['robot_port'] table")
    e.add_argument("--seed-n", type=int, default=3, metavar="N",
                   help="with --seed-from: how many of its best (iterations 1..N; 3)")
    e.add_argument("--evolve", default="joint", choices=("joint", "reward", "obs"),
                   help="which program evolves; the other stays the task's default")
    e.add_argument("--iid", type=int, default=None, metavar="N",
                   help="N independent samples of the default prompt, no feedback")
    e.add_argument("--max-cost", type=float, default=None, metavar="USD",
                   help="stop before the next LLM call once this much is spent")
    e.add_argument("--fitness", default="final", choices=("final", "robust"),
                   help="final: success at the budget (the paper's); robust: the lower of "
                        "that and success at 2x the budget (run for archive entrants only)")
    e.add_argument("--save-policies", action="store_true",
                   help="keep each trained candidate's best-seed policy in OUT/policies/<id>/ "
                        "(a bundle for the phi node and limen transfer)")
    e.add_argument("--max-mutator-failures", type=int, default=3,
                   help="stop after this many failed mutations in a row")
    g = _add_llm_flags(e)
    g.add_argument("--replay", default=None, metavar="RUN_DIR",
                   help="for --mutator replay: the recorded run")
    _add_ppo_flag(e)
    _add_budget_flags(e)
    _add_observe_flag(e)
    e.set_defaults(fn=cmd_evolve)

    a = sub.add_parser("ablate", help="the paper's configurations side by side")
    a.add_argument("--task", default="gridworld-easy")
    a.add_argument("--out", required=True, help="ablation folder (one run directory each)")
    a.add_argument("--resume", action="store_true", help="continue the ablation in --out")
    a.add_argument("--iterations", type=int, default=10, help="per evolving configuration")
    a.add_argument("--iid", type=int, default=None, metavar="N",
                   help="i.i.d. samples of the iid configuration (default: --iterations)")
    a.add_argument("--configs", default="default,reward,obs,joint,iid",
                   help="which configurations, comma-separated")
    a.add_argument("--retrain-seeds", type=int, default=10,
                   help="fresh seeds each configuration's best is re-trained on")
    a.add_argument("--mutator", default="offline", choices=("offline", "anthropic", "openai"))
    a.add_argument("--seed", type=int, default=0)
    a.add_argument("--seconds", type=float, default=900.0, help="time limit per candidate")
    a.add_argument("--memory-mb", type=int, default=8192, help="memory limit per candidate")
    a.add_argument("--workers", type=int, default=1)
    a.add_argument("--devices", default=None, metavar="0,1,...")
    a.add_argument("--workers-per-device", type=int, default=None, metavar="K",
                   help="with --devices: K workers share each GPU (default: the task's)")
    a.add_argument("--fitness", default="final", choices=("final", "robust"))
    a.add_argument("--max-cost", type=float, default=None, metavar="USD",
                   help="per configuration's run")
    _add_llm_flags(a)
    _add_ppo_flag(a)
    _add_budget_flags(a)
    a.set_defaults(fn=cmd_ablate)

    q = sub.add_parser("prompt", help="print the next mutation prompt of a run")
    q.add_argument("run")
    q.add_argument("--iteration", type=int, default=None)
    q.add_argument("--prompts", default=None)
    q.set_defaults(fn=cmd_prompt)

    v = sub.add_parser("eval", help="train and score one interface")
    v.add_argument("--task", required=True)
    v.add_argument("--interface", required=True, type=_existing("interface file"),
                   help=".py defining get_observation and compute_reward (or only the former "
                        "with --reward)")
    v.add_argument("--reward", default=None, type=_existing("reward file"),
                   help="separate .py defining compute_reward")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--json", action="store_true")
    v.add_argument("--no-sandbox", action="store_true",
                   help="train in this process instead of a limited worker (the candidate "
                        "is still traced behind the wall)")
    v.add_argument("--seconds", type=float, default=900.0)
    v.add_argument("--memory-mb", type=int, default=8192)
    v.add_argument("--policy", default=None, metavar="DIR",
                   help="save the best seed's policy and the interface there (for deployment)")
    v.add_argument("--transfer", type=int, default=None, metavar="N",
                   help="then roll the best seed's policy N episodes in native MuJoCo "
                        "(float64, another integrator build; robot mode: the same sensor "
                        "model) and print that success beside the MJX one")
    v.add_argument("--longer", type=float, default=None, metavar="F",
                   help="re-train at F times the budget on fresh seeds (checks for a collapse)")
    v.add_argument("--checkpoint", default=None, metavar="DIR",
                   help="save the training there after every chunk and, where DIR holds one "
                        "of this same training, go on from it (a stopped eval loses at most "
                        "a chunk)")
    _add_ppo_flag(v)
    _add_budget_flags(v)
    _add_observe_flag(v)
    v.set_defaults(fn=cmd_eval)

    t = sub.add_parser("transfer", help="roll a saved policy bundle in native MuJoCo")
    t.add_argument("policy", metavar="DIR",
                   help="a bundle from limen eval --policy or limen evolve --save-policies; "
                        "the result is kept as DIR/transfer.json (a run's limen show and "
                        "limen report show it beside the MJX success)")
    t.add_argument("--episodes", type=int, default=100)
    t.add_argument("--first-seed", type=int, default=0)
    t.add_argument("--task", default=None, help="default: the task the bundle names")
    t.add_argument("--json", action="store_true")
    t.add_argument("--observe", default=None, choices=("sim", "robot"),
                   help="for a bundle that does not say the mode it was trained in")
    t.set_defaults(fn=cmd_transfer)

    s = sub.add_parser("show", help="summarise a run directory")
    s.add_argument("run")
    s.set_defaults(fn=cmd_show)

    r = sub.add_parser("report", help="write an HTML report of runs or an ablation")
    r.add_argument("runs", nargs="+", metavar="RUN", help="run directories or ablation folders")
    r.add_argument("--out", default=None, help="the HTML file (default: RUN/report.html)")
    r.set_defaults(fn=cmd_report)

    add_task_parsers(sub)  # tasks, check-task (limen/cli_tasks.py)

    _add_score_parser(sub)

    args = p.parse_args(argv)
    if args.unsafe_no_sandbox:  # the workers and their tracers inherit it
        os.environ[wall.UNSAFE_ENV] = "1"
    if args.cmd in WALLED_COMMANDS:
        try:
            walled = wall.require()
        except RuntimeError as e:
            print(f"limen: {e}", file=sys.stderr)
            return 2
        if not walled:
            print("limen: --unsafe-no-sandbox: candidates are traced in an ordinary child "
                  "process, outside any OS wall", file=sys.stderr)
    if args.cmd in JAX_COMMANDS:
        from limen.training import cpu_linalg
        cpu_linalg.install()
    if not getattr(args, "json", False):
        return args.fn(args)
    with _stdout_holds_json_only() as args.json_out:
        return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
