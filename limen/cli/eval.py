"""``limen eval`` and ``limen transfer``: one interface trained and scored, one saved policy
rolled in native MuJoCo. The work is ``limen.jobs.eval_one``; this prints it."""

from __future__ import annotations

import json
from pathlib import Path

from limen.cli.common import (add_budget_flags, add_observe_flag, add_ppo_flag,
                              budget_overrides, error, existing, leave_accelerator_to_worker)


def add_parsers(sub) -> None:
    v = sub.add_parser("eval", help="train and score one interface")
    v.add_argument("--task", required=True)
    v.add_argument("--interface", required=True, type=_interface_arg,
                   help=".py defining get_observation and compute_reward (or only the former "
                        "with --reward); 'default' or 'robot-default': the task's own "
                        "(limen export writes it as a file)")
    v.add_argument("--reward", default=None, type=existing("reward file"),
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
    add_ppo_flag(v)
    add_budget_flags(v)
    add_observe_flag(v)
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


def _interface_arg(value: str) -> str:
    from limen.task_tools.export import DEFAULTS

    return value if value in DEFAULTS else existing("interface file")(value)


def print_chunks(error_name: str = "error"):
    """A line per finished chunk, flushed: a long or killed eval shows its curve so far
    (with --json, sys.stdout is stderr here)."""
    from limen.report.display import chunk_line

    def say(**event) -> None:
        if (line := chunk_line(event, error_name)) is not None:
            print(line, flush=True)
    return say


def eval_request(args):
    from limen.jobs.eval_one import EvalRequest
    from limen.training.config import trainer_preset

    from limen.task_tools.export import DEFAULTS, default_text

    ppo, preset_budget = trainer_preset(args.task, args.ppo)
    observe = args.observe or DEFAULTS.get(args.interface, "sim")
    if args.interface in DEFAULTS and DEFAULTS[args.interface] != observe:
        raise ValueError(f"--interface {args.interface} is the {DEFAULTS[args.interface]}-mode "
                         f"default: it cannot train with --observe {observe}")
    text = (default_text(args.task, observe) if args.interface in DEFAULTS
            else Path(args.interface).read_text())
    return EvalRequest(
        args.task, text, Path(args.reward).read_text() if args.reward else text,
        budget={**preset_budget, **budget_overrides(args)}, ppo=ppo, seed=args.seed,
        observe=observe, policy=args.policy, checkpoint=args.checkpoint,
        longer=args.longer, transfer=args.transfer, sandbox=not args.no_sandbox,
        seconds=args.seconds, memory_mb=args.memory_mb)


def cmd_eval(args) -> int:
    from limen.jobs.eval_one import SandboxFailure, evaluate_one, plan_eval

    if not args.no_sandbox:
        leave_accelerator_to_worker()
    try:
        plan = plan_eval(eval_request(args))
    except ValueError as e:
        return error(str(e))
    for note in [*plan.describe_rounding(), plan.describe_longer()]:
        if note:
            print(f"note: {note}", flush=True)  # with --json, sys.stdout is stderr here
    try:
        result = evaluate_one(plan, on_progress=print_chunks(plan.task.error_name))
    except SandboxFailure as e:
        return error(str(e), 3)
    if args.json:
        print(json.dumps(result.to_json()), file=args.json_out, flush=True)
    if not result.ok:
        rejected = result.failure == "rejected"
        what = "rejected" if rejected else "training failed"
        return error(f"interface {what} at stage '{result.stage}': {result.error}",
                     2 if rejected else 3)
    if not args.json:
        print_eval(plan.task, result)
    return 0


def print_eval(task, result) -> None:
    """An EvalResult for people: success per seed, stage, sizes, times, notes, warnings."""
    from limen.jobs import transfer
    from limen.training.hacking import describe

    seeds = ", ".join(f"{s:.3f}" for s in result.per_seed)
    t = result.timings or {}
    print(f"{task.name}: success {result.fitness:.3f} (per seed {seeds}) after "
          f"{result.steps_per_seed} steps per seed, stage {result.stage}; "
          f"obs dim {result.obs_dim}, reward nodes {result.reward_nodes}; "
          f"compile {t.get('compile_s', 0):.1f}s, run {t.get('run_s', 0):.1f}s")
    for note in result.notes or []:
        print(f"note: {note}")
    if result.policy:
        print(f"policy of the best seed saved to {result.policy} (interface.py, "
              "policy.npz, policy.json: the bundle the phi node's policy parameter takes)")
    if hacked := describe(result.hacking):
        print(f"warning: possible reward hacking: {hacked}")
    if moved := result.transfer:
        best = max(result.per_seed) if result.per_seed else None
        print(transfer.describe(moved, best) if "success" in moved else
              f"error: the transfer rollouts failed: {moved.get('error')}")
    if at := result.at_budget:
        seeds = ", ".join(f"{s:.3f}" for s in at["per_seed"])
        print(f"at the budget ({at['steps']:,} steps per seed, checkpoint "
              f"{at['checkpoint']}, the same seeds): success {at['fitness']:.3f} "
              f"(per seed {seeds})")


def _bundle_task(args, policy):
    """The bundle's task (its name as given, and the task in the mode it was trained in);
    ValueError if it cannot roll."""
    from limen.core.task import load_task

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
    return task_name, task


def cmd_transfer(args) -> int:
    """Native-MuJoCo transfer of a policy trained elsewhere (a GPU's bundle, here on the
    CPU): the bundle's interface and policy, in the mode it was trained in."""
    from limen.core.task import worker_env
    from limen.jobs import transfer
    from limen.jobs.eval_one import TRANSFER
    from limen.safety.sandbox import Limits, Worker
    from limen.training.policy import load_policy

    try:
        policy = load_policy(args.policy)
        task_name, task = _bundle_task(args, policy)
    except (OSError, ValueError, KeyError) as e:
        return error(str(e))
    text = policy.interface_source
    with Worker(Limits(3600.0, 8192), env=worker_env(task)) as w:  # the interface is untrusted
        out = w.run(TRANSFER, {"task": task_name,
                               "observation": text, "reward": text,
                               "policy_dir": str(Path(args.policy).resolve()),
                               "episodes": args.episodes, "observe": task.observe,
                               "first_seed": args.first_seed})
    if not out.ok:
        return error(f"the transfer rollouts failed ({out.kind}): {out.error}", 3)
    result = transfer.keep(args.policy, out.value, task_name, policy.config.get("success"))
    if args.json:
        print(json.dumps(result), file=args.json_out, flush=True)
    else:
        print(transfer.describe(result, result["mjx_success"]))
    return 0
