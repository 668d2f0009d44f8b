"""``limen show``, ``limen report`` and ``limen score``: reading what runs and robots left
behind (run directories, ablation folders, bags)."""

from __future__ import annotations

import json
from pathlib import Path

from limen.cli.common import error, existing


def add_parsers(sub) -> None:
    s = sub.add_parser("show", help="summarise a run directory")
    s.add_argument("run")
    s.set_defaults(fn=cmd_show)
    r = sub.add_parser("report", help="write an HTML report of runs or an ablation")
    r.add_argument("runs", nargs="+", metavar="RUN", help="run directories or ablation folders")
    r.add_argument("--out", default=None, help="the HTML file (default: RUN/report.html)")
    r.set_defaults(fn=cmd_report)
    c = sub.add_parser("score", help="recompute φ, R and success from a recorded bag")
    c.add_argument("bag", type=existing("bag", Path.exists),
                   help="rosbag2 directory written by the limen_ros sim node")
    c.add_argument("--interface", required=True, type=existing("interface file"),
                   help="exported interface .py")
    c.add_argument("--task", default=None, help="default: the task named in the bag")
    c.add_argument("--json", action="store_true")
    c.set_defaults(fn=cmd_score)


def cmd_show(args) -> int:
    from rich.console import Console

    from limen.core.record import total_cost
    from limen.evolution.runs import load_run
    from limen.report.display import archive_table, candidates_table, hacking_lines

    try:
        run = load_run(args.run)
    except ValueError as e:
        return error(str(e))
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


def cmd_report(args) -> int:
    """One self-contained HTML page for runs (and ablation folders)."""
    from limen.report.page import write_report

    out = Path(args.out) if args.out else Path(args.runs[0]) / "report.html"
    try:
        path = write_report(args.runs, out)
    except ValueError as e:
        return error(str(e))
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
