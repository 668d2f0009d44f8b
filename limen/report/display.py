"""Progress display for ``limen evolve`` and the tables of ``limen show``."""

from __future__ import annotations

import time

from rich.console import Console
from rich.live import Live
from rich.table import Table

from limen.core.archive import OBS_DIM_EDGES, REWARD_NODE_EDGES, Archive
from limen.core.record import cost
from limen.training.hacking import _mean, describe


def _fmt(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


class Progress:
    """Turns loop events into a live status line (TTY) or one plain line per event."""

    def __init__(self, total: int, console: Console | None = None):
        self.console = console or Console()
        self.total = total
        self.t0 = time.time()
        self.best = None
        self.current = "-"
        self.stage = "-"
        self.cost = 0.0
        self.live = None
        if self.console.is_terminal:
            self.live = Live(self._status(), console=self.console, refresh_per_second=4,
                             transient=True)
            self.live.start()

    def _status(self):
        elapsed = time.time() - self.t0
        return (f"[bold]iteration[/] {self.current}/{self.total - 1}  "
                f"[bold]best[/] {_fmt(self.best)}  [bold]stage[/] {self.stage}  "
                f"[bold]elapsed[/] {elapsed:.0f}s" + self._cost())

    def _cost(self) -> str:
        return f"  [bold]LLM cost[/] ${self.cost:.4f}" if self.cost else ""

    def _refresh(self):
        if self.live:
            self.live.update(self._status())

    def __call__(self, kind: str, **d):
        if kind == "resume":
            self.best = d["best"]["fitness"] if d.get("best") else None
            self.cost = d.get("cost") or 0.0
            if d["done"]:
                torn = f", dropped {d['torn']} torn line" if d.get("torn") else ""
                self.console.print(f"resuming: {d['done']} of {d['total']} candidates already "
                                   f"evaluated{torn}")
        elif kind == "start":
            self.current, self.stage = d["iteration"], "mutate"
            note = d.get("note") or ""
            self.console.print(f"[dim]{d['id']}[/] parent {d.get('parent') or '-'}: {note}")
        elif kind == "stage":
            chunk = f" {d['chunk']}/{d['chunks']}" if d.get("chunk") else ""
            point = f" success {_mean(d['point']['success']):.2f}" if d.get("point") else ""
            self.stage = d["stage"] + chunk + point
        elif kind == "batch":
            self.console.print(f"[dim]the genome trainer built in {d['build_s']:.0f} s "
                               f"(compile {d['compile_s']:.0f} s): one for every genome[/]")
        elif kind == "stop":
            self.console.print(f"[yellow]{d['reason']}[/]")
        elif kind == "done":
            r = d["record"]  # named: parallel workers finish out of order
            self.cost += cost(r)
            self.best = d["best"]["fitness"] if d.get("best") else self.best
            if r.get("ok"):
                seeds = " ".join(f"{s:.2f}" for s in r.get("per_seed", []))
                msg = (f"  -> {r['id']} success {r['fitness']:.3f} [{seeds}] at {r['stage']}, "
                       f"obs {r['obs_dim']}, R nodes {r['reward_nodes']}, {d['status']}, "
                       f"{r.get('seconds', 0):.0f}s")
                if r.get("resumed"):  # the rest of a training a stopped run had begun
                    at = r["resumed"]
                    msg += f", went on from chunk {at['chunk']}/{at['chunks']}"
            else:
                msg = f"  -> {r['id']} [red]failed at {r['stage']}[/]: {r.get('error')}"
            self.console.print(msg, highlight=False)
            self.console.print(f"     best so far {_fmt(self.best)}, archive "
                               f"{d['stats']['elites']} cells, elapsed "
                               f"{time.time() - self.t0:.0f}s" + self._cost(), style="dim")
        self._refresh()

    def close(self):
        if self.live:
            self.live.stop()


def chunk_line(d: dict, error_name: str = "error") -> str | None:
    """One line for a finished training chunk (`limen eval`), None for other events;
    the task's distance from success under the task's own name (``Task.error_name``)."""
    p = d.get("point")
    if not p:
        return None
    seeds = " ".join(f"{s:.2f}" for s in p["success"])
    error = f", {error_name} {_mean(p['error']):.4g}" if "error" in p else ""
    return (f"{d['stage']} {d['chunk']}/{d['chunks']}: {p['steps']:,} steps per seed, "
            f"success {_mean(p['success']):.3f} [{seeds}], episode length "
            f"{_mean(p['length']):.0f}{error}, {p['run_s']:.0f}s of training")


def _edges_labels(edges):
    lows = (0,) + tuple(edges)
    highs = tuple(e - 1 for e in edges) + (None,)
    return [f"{a}-{b}" if b is not None else f"{a}+" for a, b in zip(lows, highs)]


def archive_table(archive: Archive) -> Table:
    table = Table(title="archive: best success per cell (obs dim x reward AST nodes)")
    table.add_column("obs dim \\ R nodes")
    for label in _edges_labels(REWARD_NODE_EDGES):
        table.add_column(label, justify="right")
    obs_labels = _edges_labels(OBS_DIM_EDGES)
    obs_labels[0] = "1-15"
    for i, label in enumerate(obs_labels):
        row = []
        for j in range(len(REWARD_NODE_EDGES) + 1):
            e = archive.cells.get((i, j))
            row.append(f"{e['fitness']:.2f} {e['id']}" if e else "")
        table.add_row(label, *row)
    return table


def hacking_lines(records: list[dict]) -> list[str]:
    """One line per full-budget record whose success peaked and collapsed."""
    return [f"{r['id']}: {describe(r['hacking'])}" for r in records
            if (r.get("hacking") or {}).get("collapsed")]


def candidates_table(records: list[dict]) -> Table:
    table = Table(title="candidates")
    for col in ("id", "parent", "stage", "success", "per seed", "obs", "R nodes", "s", "note"):
        table.add_column(col, overflow="fold")
    for r in records:
        seeds = " ".join(f"{s:.2f}" for s in r.get("per_seed", []))
        fit = f"{r['fitness']:.3f}" if r.get("ok") else "[red]failed[/]"
        if r.get("fitness_2x") is not None:
            fit += f" (final {r['fitness_final']:.3f}, 2x {r['fitness_2x']:.3f})"
        if (r.get("hacking") or {}).get("collapsed"):
            fit += " [yellow]collapsed[/]"
        if moved := r.get("transfer"):  # limen transfer of its saved policy
            fit += f" (native {moved['success']:.2f})"
        note = r.get("note", "") if r.get("ok") else f"{r.get('note', '')} | {r.get('error', '')}"
        table.add_row(r["id"], r.get("parent") or "-", r.get("stage", "-"), fit, seeds,
                      str(r.get("obs_dim") or "-"), str(r.get("reward_nodes") or "-"),
                      f"{r.get('seconds', 0):.0f}", note[:160])
    return table
