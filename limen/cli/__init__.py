"""``limen``: evolve interfaces, score one interface, show a run, list and check tasks.

A thin shell: each command module adds its parsers and prints what a library call
returns (evolve.py: evolve, ablate, prompt; eval.py: eval, transfer; runs.py: show,
report, score; tasks.py: tasks, check-task, new-task; common.py: shared flags)."""

from __future__ import annotations

import argparse
import os
import sys

from limen.cli import eval as eval_commands
from limen.cli import evolve, runs, tasks
from limen.cli.common import stdout_holds_json_only
from limen.safety import wall

# The commands that may run a task's JAX code in this process: they install the CPU
# lowerings first (limen/training/cpu_linalg.py says why and where).
JAX_COMMANDS = ("evolve", "ablate", "eval", "score", "check-task")
WALLED_COMMANDS = ("evolve", "ablate", "eval", "transfer")  # they trace candidates


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="limen", description=__doc__.split("\n\n")[0])
    p.add_argument("--unsafe-no-sandbox", action="store_true",
                   help="trace candidates in an ordinary child process where bubblewrap "
                        "cannot wall them in (limen/safety/wall.py); never on a shared machine")
    sub = p.add_subparsers(dest="cmd", required=True)
    for commands in (evolve, eval_commands, runs, tasks):
        commands.add_parsers(sub)
    return p


def _walled(args) -> bool:
    """Whether the command may go on: a tracing command needs the wall (or the user's
    --unsafe-no-sandbox, said aloud)."""
    if args.unsafe_no_sandbox:  # the workers and their tracers inherit it
        os.environ[wall.UNSAFE_ENV] = "1"
    if args.cmd not in WALLED_COMMANDS:
        return True
    try:
        walled = wall.require()
    except RuntimeError as e:
        print(f"limen: {e}", file=sys.stderr)
        return False
    if not walled:
        print("limen: --unsafe-no-sandbox: candidates are traced in an ordinary child "
              "process, outside any OS wall", file=sys.stderr)
    return True


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if not _walled(args):
        return 2
    if args.cmd in JAX_COMMANDS:
        from limen.training import cpu_linalg
        cpu_linalg.install()
    if not getattr(args, "json", False):
        return args.fn(args)
    with stdout_holds_json_only() as args.json_out:
        return args.fn(args)
