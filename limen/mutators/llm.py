"""The LLM mutator: build the prompt, ask the model, read an interface out of the
reply. The prompt and reply go back in the proposal's meta (``transcript``), and
the loop stores them, so every run can be replayed without a network."""

from __future__ import annotations

from limen.mutators import parse, prompt
from limen.mutators.base import MutationContext, MutationError, Proposal, record_interface
from limen.mutators.clients import LLMError
from limen.mutators.cost import Prices


def read_reply(text: str, ctx: MutationContext, transcript: dict, llm: dict) -> Proposal:
    """A proposal from a reply's text, or a MutationError carrying the transcript."""
    meta = {"transcript": transcript, "llm": llm}
    try:
        iface, info = parse.interface(text, record_interface(ctx.parent))
    except parse.NoCode as e:
        cut = transcript.get("stop_reason") in ("max_tokens", "length")
        raise MutationError(f"{e}{'; the reply hit the token limit' if cut else ''}",
                            meta) from None
    meta["parsed"] = info
    note = parse.idea(text) or f"{info['observation']} observation, {info['reward']} reward"
    return Proposal(iface, note, meta)


class LLMMutator:
    def __init__(self, client, templates: prompt.Templates | None = None,
                 prices: Prices | None = None):
        self.client = client
        self.name = client.provider
        self.templates = templates or prompt.Templates()
        self.prices = prices or Prices()
        self.unpriced: set[str] = set()

    def propose(self, ctx: MutationContext) -> Proposal:
        system, user = prompt.build(ctx, self.templates, ctx.evolve, ctx.iid)
        transcript = {"system": system, "prompt": user, "parent": ctx.parent["id"],
                      "provider": self.client.provider, "model": self.client.s.model}
        try:
            reply = self.client.complete(system, user)
        except LLMError as e:
            transcript["error"] = str(e)
            transcript["fatal"] = e.fatal
            llm = {"model": self.client.s.model, "input_tokens": 0, "output_tokens": 0,
                   "cost_usd": 0.0}
            raise MutationError(str(e), {"transcript": transcript, "llm": llm},
                                fatal=e.fatal) from None
        cost = self.prices.cost(reply.model, reply.input_tokens, reply.output_tokens)
        llm = {"model": reply.model, "input_tokens": reply.input_tokens,
               "output_tokens": reply.output_tokens, "cost_usd": cost or 0.0,
               "seconds": round(reply.seconds, 3)}
        if cost is None:
            llm["unpriced"] = True  # not in the price table: counted as 0
        transcript.update(reply=reply.text, model=reply.model, stop_reason=reply.stop_reason,
                          input_tokens=reply.input_tokens, output_tokens=reply.output_tokens)
        return read_reply(reply.text, ctx, transcript, llm)
