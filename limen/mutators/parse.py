"""Reading an interface out of a model's reply.

Replies come as prose plus fenced code blocks, sometimes one block with both
functions, sometimes one block each, sometimes bare code. For each function the
last block that defines it wins; a function the reply leaves out is inherited from
the parent (which is how reward-only and observation-only modes work). A block
that names a function but does not parse is kept as it is, so the checker rejects
it at its syntax stage with a real message instead of it silently disappearing.
"""

from __future__ import annotations

import ast
import re

from limen.safety.program import OBS_FN, REWARD_FN, Interface

FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)(?:```|\Z)", re.S)
CODE_LANGS = {"", "python", "py", "python3"}


class NoCode(ValueError):
    """The reply holds neither function."""


def blocks(text: str) -> list[str]:
    found = [body for lang, body in FENCE.findall(text) if lang.lower() in CODE_LANGS]
    if not found and ("def " + OBS_FN in text or "def " + REWARD_FN in text):
        found = [text]  # bare code, no fences
    return [b.strip("\n") + "\n" for b in found if b.strip()]


def _defines(code: str, name: str) -> bool | None:
    """True / False if the code parses, None if it does not."""
    try:
        tree = ast.parse(code)
    except SyntaxError:
        return None
    return any(isinstance(n, ast.FunctionDef) and n.name == name for n in tree.body)


def _pick(codes: list[str], name: str) -> str | None:
    for code in reversed(codes):
        if _defines(code, name):
            return code
    for code in reversed(codes):
        if _defines(code, name) is None and re.search(rf"\bdef\s+{name}\s*\(", code):
            return code
    return None


def idea(text: str) -> str:
    """The reply's one-line summary: its ``Idea:`` line, else its first prose line."""
    prose = FENCE.sub("", text)
    lines = [ln.strip(" #*-") for ln in prose.splitlines() if ln.strip(" #*-")]
    for ln in lines:
        if ln.lower().startswith("idea:"):
            return ln[5:].strip()[:200]
    return lines[0][:200] if lines else ""


def interface(text: str, parent: Interface) -> tuple[Interface, dict]:
    """The interface a reply proposes, and which parts it wrote or inherited."""
    codes = blocks(text)
    obs, rew = _pick(codes, OBS_FN), _pick(codes, REWARD_FN)
    if obs is None and rew is None:
        raise NoCode(f"the reply has no code defining {OBS_FN} or {REWARD_FN} "
                     f"({len(codes)} code block(s), {len(text)} characters)")
    info = {"blocks": len(codes), "observation": "inherited" if obs is None else "written",
            "reward": "inherited" if rew is None else "written"}
    return Interface(obs or parent.observation, rew or parent.reward), info
