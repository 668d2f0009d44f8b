"""The README and docs/ stay honest: every link between them resolves, and the README's
five-minute tour runs as written (on the CPU, at the tests' tiny budget; the two lines that
need an API key or a GPU are named and left out)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

from conftest import TINY

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TINY_FLAGS = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
NEEDS_MORE = ("--mutator anthropic", "--devices", "limen transfer")  # a key, a GPU, its policy


def links(page: Path) -> list[str]:
    return [t for t in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text())
            if not re.match(r"[a-z]+://", t)]


def test_every_link_in_the_readme_and_docs_resolves():
    broken = [f"{p.relative_to(ROOT)} -> {t}" for p in PAGES for t in links(p)
              if not (p.parent / t).exists()]
    assert broken == []
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250
    readme_links = {(ROOT / t).resolve() for t in links(ROOT / "README.md")}
    missing = [p.name for p in PAGES[1:] if p.resolve() not in readme_links]
    assert missing == [], f"docs pages the README does not lead to: {missing}"


def tour() -> tuple[list[str], str]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## A five-minute tour"):]
    section = section[:section.index("\n## ", 5)]
    commands = re.findall(r"^    (limen .+?)(?:\s+#.*)?$", section, re.M)
    snippet = "\n".join(x[4:] for x in section.split("\n")
                        if x.startswith("    ") and not x.startswith("    limen"))
    return commands, snippet


def run(line: str, cwd: Path):
    argv = shlex.split(line)
    extra = TINY_FLAGS if argv[1] in ("eval", "evolve") else []
    r = subprocess.run([sys.executable, "-m", "limen.cli", *argv[1:], *extra], cwd=cwd,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{line}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return r


def test_the_readme_tour_runs_as_written(tmp_path):
    commands, snippet = tour()
    left_out = [c for c in commands if any(m in c for m in NEEDS_MORE)]
    assert len(left_out) == 3 and len(commands) >= 8
    # ./run.sh's run, in small: the tour reads runs/demo
    run("limen evolve --task gridworld-easy --mutator offline --iterations 1 --out runs/demo",
        tmp_path)
    for line in commands:
        if line not in left_out:
            run(line, tmp_path)
    assert (tmp_path / "easy.py").is_file() and (tmp_path / "runs/demo/report.html").is_file()
    (tmp_path / "toy.py").write_text(snippet)  # the toy interface, as the README gives it
    out = run("limen eval --task gridworld-easy --interface toy.py", tmp_path).stdout
    assert "gridworld-easy: success" in out
