"""What the ``limen`` commands share: flags, their mapping onto Settings, stdout for --json,
signals. Each command module (evolve.py, eval.py, runs.py, tasks.py) adds its parsers."""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import sys
from dataclasses import fields
from pathlib import Path

BUDGET_FLAGS = ("cascade_steps", "full_steps", "cascade_threshold", "seeds", "num_envs",
                "num_steps", "eval_episodes", "chunks", "cascade_metric")
_BUDGET_KIND = {"cascade_threshold": float, "cascade_metric": str}
# Settings fields the flags give in another shape than a flag of the field's own name:
SHAPED = {"budget": "the budget flags", "ppo": "--ppo PRESET", "llm": "the LLM flags",
          "devices": "--devices 0,1", "iid": "--iid N (iterations and iid)"}
NOT_FLAGS = {"top_k": "prompt composition (mutators/prompt.py): a setting of the method",
             "diverse_n": "prompt composition", "failures_n": "prompt composition"}


def existing(kind: str, test=Path.is_file):
    """An argparse type for a path that must be there: a typo is an error at parse time,
    before JAX or the task loads (seconds), and a missing --reward is one, not a traceback."""
    def check(value: str) -> str:
        if not test(Path(value)):
            raise argparse.ArgumentTypeError(f"{kind} not found: {value}")
        return value
    return check


def add_budget_flags(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("budget (defaults: the task's own)")
    for name in BUDGET_FLAGS:
        g.add_argument("--" + name.replace("_", "-"), type=_BUDGET_KIND.get(name, int),
                       default=None)


def budget_overrides(args) -> dict:
    from limen.core.task import cascade_metric_error

    metric = getattr(args, "cascade_metric", None)
    if metric is not None and (why := cascade_metric_error(metric, "--cascade-metric")):
        raise ValueError(why)
    return {k: getattr(args, k) for k in BUDGET_FLAGS if getattr(args, k) is not None}


def add_ppo_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ppo", default=None, metavar="PRESET",
                   help="a trainer preset of the task: 'paper' is the reference's inner loop "
                        "(recurrent PPO, 8192 envs on the gridworlds; Brax's PPO settings on "
                        "MuJoCo); default: LIMEN's own trainer")


def add_observe_flag(p: argparse.ArgumentParser):
    p.add_argument("--observe", default=None, choices=("sim", "robot"),
                   help="what φ reads: sim (the default), the whole simulator state (the "
                        "paper's); robot, only the task's sensors, with their noise "
                        "(deployable; the reward still reads everything, the critic gets the "
                        "privileged state)")


def add_llm_flags(p: argparse.ArgumentParser):
    from limen.mutators.clients import DEFAULT_MODELS

    g = p.add_argument_group("LLM mutators")
    g.add_argument("--model", default=None,
                   help=f"default for anthropic: {DEFAULT_MODELS['anthropic']}; checked "
                        f"against the endpoint's model list before the run starts")
    g.add_argument("--base-url", default=None, help="API endpoint (vLLM, Ollama, OpenRouter ...)")
    g.add_argument("--api-key-env", default=None, help="variable holding the key")
    g.add_argument("--llm-timeout", type=float, default=None, help="seconds per attempt (120)")
    g.add_argument("--llm-retries", type=int, default=None, help="retries on 429/5xx (4)")
    g.add_argument("--max-tokens", type=int, default=None,
                   help="reply limit, thinking included (anthropic 16000, openai 4096)")
    g.add_argument("--temperature", type=float, default=None,
                   help="sampling temperature (the model's default)")
    g.add_argument("--prompts", default=None, help="directory overriding limen/prompts/*.md")
    g.add_argument("--prices", default=None, help="price table overriding the built-in one")
    return g


def llm_settings(args) -> dict:
    keys = {"model": args.model, "base_url": args.base_url, "api_key_env": args.api_key_env,
            "timeout": args.llm_timeout, "max_retries": args.llm_retries,
            "max_tokens": args.max_tokens, "temperature": args.temperature}
    return {k: v for k, v in keys.items() if v is not None}


def device_list(text: str | None) -> list[str] | None:
    return None if text is None else [d for d in text.split(",") if d]


def settings_from_args(args, **given):
    """New Settings from a command's flags: each field a flag of its own name sets (the
    names are checked against Settings: tests/test_cli.py), the SHAPED ones mapped here,
    ``given`` on top. ValueError for a bad one."""
    from limen.core.settings import Settings
    from limen.training.config import trainer_preset

    ppo, preset_budget = trainer_preset(args.task, args.ppo)
    plain = {f.name: getattr(args, f.name, None) for f in fields(Settings)
             if f.name not in SHAPED and f.name not in NOT_FLAGS}
    return Settings.start({**plain, "budget": {**preset_budget, **budget_overrides(args)},
                           "ppo": ppo, "llm": llm_settings(args),
                           "devices": device_list(args.devices), **given})


def leave_accelerator_to_worker() -> None:
    """This process only reads code and keeps records; the sandboxed worker trains and
    must get the accelerator (and its memory) to itself."""
    import jax
    jax.config.update("jax_platforms", "cpu")


def stop_on_signals() -> None:
    """Stop on SIGTERM as on Ctrl-C: workers closed, finished candidates kept, exit 130.
    `kill`, systemd and launch files stop a run with SIGTERM, and a background job of a
    non-interactive shell ignores SIGINT, so SIGTERM is often the only graceful stop."""
    from limen.core import stop
    stop.on_signals(signal.SIGINT, signal.SIGTERM)


def error(message: str, code: int = 2) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


@contextlib.contextmanager
def stdout_holds_json_only():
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
