"""Replays a recorded run's model replies, in order, with no network.

Given the same task, settings and seed, the loop samples the same parents, the
replies parse to the same interfaces and training is seeded the same way, so the
replayed run rebuilds the recorded archive. A parent that differs from the
recorded one is noted on the candidate (the replay has diverged).
"""

from __future__ import annotations

import json
from pathlib import Path

from limen.mutators.base import MutationContext, MutationError, Proposal
from limen.mutators.llm import read_reply


class ReplayMutator:
    name = "replay"

    def __init__(self, source: str | Path):
        self.source = Path(source)
        if not (self.source / "llm").is_dir():
            raise ValueError(f"{self.source} has no recorded replies (no llm/ folder); "
                             "replay needs the run directory of an LLM run")

    def propose(self, ctx: MutationContext) -> Proposal:
        path = self.source / "llm" / f"c{ctx.iteration:04d}.json"
        if not path.is_file():
            raise MutationError(f"the recorded run has no reply for iteration {ctx.iteration} "
                                f"({path})", fatal=True)
        rec = json.loads(path.read_text())
        transcript = {**rec, "replayed_from": str(path)}
        llm = {"model": rec.get("model"), "input_tokens": 0, "output_tokens": 0,
               "cost_usd": 0.0, "recorded_input_tokens": rec.get("input_tokens", 0),
               "recorded_output_tokens": rec.get("output_tokens", 0)}
        if "error" in rec:
            raise MutationError(rec["error"], {"transcript": transcript, "llm": llm},
                                fatal=bool(rec.get("fatal")))
        proposal = read_reply(rec["reply"], ctx, transcript, llm)
        if rec.get("parent") != ctx.parent["id"]:
            proposal.meta["diverged"] = (f"recorded parent {rec.get('parent')}, "
                                         f"replayed parent {ctx.parent['id']}")
        return proposal
