"""``limen evolve``, ``limen ablate`` and ``limen prompt``: the commands that run (or look
into) evolutions."""

from __future__ import annotations

from limen.cli.common import (add_budget_flags, add_llm_flags, add_observe_flag, add_ppo_flag,
                              device_list, error, leave_accelerator_to_worker,
                              settings_from_args, stop_on_signals)


def add_parsers(sub) -> None:
    _add_evolve_parser(sub)
    _add_ablate_parser(sub)
    q = sub.add_parser("prompt", help="print the next mutation prompt of a run")
    q.add_argument("run")
    q.add_argument("--iteration", type=int, default=None)
    q.add_argument("--prompts", default=None)
    q.set_defaults(fn=cmd_prompt)


def _add_run_flags(e, *, per_config: bool = False) -> None:
    """Where and how long candidates train: evolve's and ablate's alike."""
    e.add_argument("--task", default="gridworld-easy")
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
    e.add_argument("--fitness", default="final", choices=("final", "robust"),
                   help="final: success at the budget (the paper's); robust: the lower of "
                        "that and success at 2x the budget (run for archive entrants only)")
    e.add_argument("--max-cost", type=float, default=None, metavar="USD",
                   help="per configuration's run" if per_config else
                        "stop before the next LLM call once this much is spent")
    add_ppo_flag(e)
    add_budget_flags(e)


def _add_evolve_parser(sub) -> None:
    e = sub.add_parser("evolve", help="run an evolution")
    e.add_argument("--iterations", type=int, default=None, help="mutations after the default (10)")
    e.add_argument("--mutator", default="offline",
                   choices=("offline", "anthropic", "openai", "replay"),
                   help="offline needs no key; anthropic reads ANTHROPIC_API_KEY, openai "
                        "OPENAI_API_KEY; replay re-runs the replies recorded in --replay")
    e.add_argument("--out", required=True, help="run directory")
    e.add_argument("--resume", action="store_true", help="continue the run in --out")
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
    e.add_argument("--save-policies", action="store_true",
                   help="keep each trained candidate's best-seed policy in OUT/policies/<id>/ "
                        "(a bundle for the phi node and limen transfer)")
    e.add_argument("--max-mutator-failures", type=int, default=3,
                   help="stop after this many failed mutations in a row")
    g = add_llm_flags(e)
    g.add_argument("--replay", default=None, metavar="RUN_DIR",
                   help="for --mutator replay: the recorded run")
    _add_run_flags(e)
    add_observe_flag(e)
    e.set_defaults(fn=cmd_evolve)


def _add_ablate_parser(sub) -> None:
    a = sub.add_parser("ablate", help="the paper's configurations side by side")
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
    add_llm_flags(a)
    _add_run_flags(a, per_config=True)
    a.set_defaults(fn=cmd_ablate)


def evolve_settings(args, store):
    """The run's Settings: those it was started with (``--resume``: Settings.resume says
    what may change), else the flags'. ValueError for a bad one."""
    from limen.core.settings import Settings
    from limen.training.config import trainer_preset

    if args.resume and store.exists():
        task = store.settings().get("task", args.task)
        given = {"iterations": args.iterations, "max_cost": args.max_cost,
                 "devices": device_list(args.devices), "workers": args.workers,
                 "workers_per_device": args.workers_per_device, "batch": args.batch,
                 "save_policies": args.save_policies, "observe": args.observe,
                 "ppo": trainer_preset(task, args.ppo)[0] if args.ppo else None}
        return Settings.resume(store, given)
    if args.iid is not None:  # N i.i.d. samples: the iterations are those samples
        return settings_from_args(args, iid=True, iterations=args.iid)
    return settings_from_args(args)


def cmd_evolve(args) -> int:
    from rich.console import Console

    leave_accelerator_to_worker()
    from limen.core.store import RunStore
    from limen.evolution.evolve import Evolution
    from limen.report.display import Progress

    console = Console()
    store = RunStore(args.out)
    if store.exists() and not args.resume:
        console.print(f"[red]{args.out} already holds a run[/]: pass --resume to continue it, "
                      "or choose another --out")
        return 2
    try:
        settings = evolve_settings(args, store)
        evo = Evolution(settings, store)
    except ValueError as e:  # a bad setting, a missing key: before anything runs
        console.print(f"[red]error:[/] {e}")
        return 2
    progress = Progress(settings.iterations + 1, console)
    evo.emit = progress
    stop_on_signals()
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
    return _evolve_summary(console, evo, best)


def _evolve_summary(console, evo, best) -> int:
    from limen.core.record import trained_default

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
                  f"exported to {evo.store.root / 'best_interface.py'}")
    return 0


def cmd_prompt(args) -> int:
    """Print the prompt the loop would send next (no model is called)."""
    leave_accelerator_to_worker()
    from limen.core.record import is_elite
    from limen.core.settings import Settings
    from limen.core.store import RunStore
    from limen.evolution.evolve import Evolution
    from limen.mutators import prompt

    store = RunStore(args.run)
    if not store.exists():
        return error(f"no run at {args.run}")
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


def cmd_ablate(args) -> int:
    from rich.console import Console

    leave_accelerator_to_worker()
    from limen.studies.ablate import Ablation

    console = Console()
    try:
        if args.resume:
            ablation = Ablation(args.out)
        else:
            ablation = Ablation(args.out, settings_from_args(args), args.configs.split(","),
                                args.iid, args.retrain_seeds)
            if ablation.exists():
                console.print(f"[red]{args.out} already holds an ablation[/]: pass --resume "
                              "to continue it, or choose another --out")
                return 2
    except ValueError as e:
        console.print(f"[red]error:[/] {e}")
        return 2
    return _run_ablation(console, ablation)


def _run_ablation(console, ablation) -> int:
    from limen.report.display import Progress

    def progress(config, settings):
        console.print(f"[bold]== {config}[/] ({ablation.folder / config})")
        return Progress(settings.iterations + 1, console)

    stop_on_signals()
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
