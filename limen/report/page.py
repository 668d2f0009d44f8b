"""``limen report``: one self-contained HTML page for one or more runs (or an ablation).

Figures are PNGs embedded as base64; the page loads nothing else. Everything taken
from a run (code, notes, errors, names) is escaped: generated code is untrusted. The
page's one script reports a figure that failed to decode on the console, which is
what the headless-browser test watches.
"""

from __future__ import annotations

import difflib
import html
import json
from pathlib import Path

from limen.core.record import total_cost, trained_default
from limen.report import figures
from limen.training.hacking import describe
from limen.evolution.runs import load_run
from limen.jobs.transfer import describe as describe_transfer

CHECK_FIGURES = """<script>
window.addEventListener("load", () => {
  for (const img of document.images)
    if (!img.complete || img.naturalWidth === 0) console.error("figure failed: " + img.alt);
});
</script>"""

STYLE = """<style>
body { font-family: sans-serif; max-width: 1100px; margin: 1em auto; color: #222; }
table { border-collapse: collapse; margin: .5em 0; font-size: 14px; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; }
pre { background: #f6f6f6; padding: .6em; overflow-x: auto; font-size: 12px; }
.add { color: #067d17; } .del { color: #b31d28; } .hunk { color: #6f42c1; }
.warn { color: #a05a00; } figure { margin: .5em 0; } img { max-width: 100%; }
h2 { border-bottom: 2px solid #ddd; }
</style>"""


def _e(x) -> str:
    return html.escape(str(x))


def _img(b64: str, alt: str) -> str:
    return f'<figure><img alt="{_e(alt)}" src="data:image/png;base64,{b64}"></figure>'


def _table(head: list[str], rows: list[list]) -> str:
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def source(record: dict) -> str:
    obs, rew = record.get("observation") or "", record.get("reward") or ""
    return obs if obs == rew else f"{obs.rstrip()}\n\n{rew}"


def diff_html(old: str, new: str, old_name: str, new_name: str) -> str:
    lines = []
    for line in difflib.unified_diff(old.splitlines(), new.splitlines(), old_name, new_name,
                                     lineterm=""):
        cls = {"+": "add", "-": "del", "@": "hunk"}.get(line[:1], "")
        lines.append(f'<span class="{cls}">{_e(line)}</span>' if cls else _e(line))
    return "<pre>" + ("\n".join(lines) or "(no change)") + "</pre>"


def summary(runs: list[dict]) -> str:
    rows = []
    for run in runs:
        recs, s = run["records"], run["settings"]
        default = trained_default(recs)
        best = run["archive"].stats()["best"]
        seconds = sum(r.get("seconds") or 0 for r in recs)
        task = s.get("task") + (" (robot mode)" if s.get("observe") == "robot" else "")
        rows.append([_e(run["name"]), _e(task), _e(s.get("mutator")),
                     _e(s.get("evolve", "joint") + (" iid" if s.get("iid") else "")),
                     len(recs), sum(1 for r in recs if not r.get("ok")),
                     f"{default['fitness']:.3f}" if default else "-",
                     f'<b class="best" data-run="{_e(run["name"])}">'
                     f'{"-" if best is None else format(best, ".3f")}</b>',
                     f"${total_cost(recs):.4f}", f"{seconds / 60:.1f}"])
    return _table(["run", "task", "mutator", "mode", "candidates", "failed", "default success",
                   "best success", "LLM cost", "minutes"], rows)


def hacking_section(run: dict) -> str:
    flagged = [r for r in run["records"] if (r.get("hacking") or {}).get("collapsed")]
    checked = sum(1 for r in run["records"] if "hacking" in r)
    if not flagged:
        return (f"<p>Hacking check: none of the {checked} full-budget candidates' success "
                "peaked and collapsed while the training return rose.</p>")
    rows = [[_e(r["id"]), f"{r['fitness']:.3f}", f'<span class="warn">{_e(describe(r["hacking"]))}'
             "</span>"] for r in flagged]
    return (f"<p class='warn'>Hacking check: {len(flagged)} of {checked} full-budget candidates "
            "collapsed (success fell by at least 0.3 from a checkpoint while the return rose)."
            "</p>" + _table(["candidate", "final success", "evidence"], rows))


def best_section(run: dict) -> str:
    best = run["best"]
    if best is None:
        return "<p>No candidate trained successfully.</p>"
    by_id = {r["id"]: r for r in run["records"]}
    parent = by_id.get(best.get("parent"))
    seeds = ", ".join(f"{s:.3f}" for s in best.get("per_seed", []))
    robust = (f"; final {best['fitness_final']:.3f}, at 2x the budget {best['fitness_2x']:.3f}"
              if best.get("fitness_2x") is not None else "")
    out = [f"<p>Best: <b>{_e(best['id'])}</b> (iteration {best['iteration']}): success "
           f"{best['fitness']:.3f} (per seed {seeds}){robust}; observation dimension "
           f"{best.get('obs_dim')}, reward AST nodes {best.get('reward_nodes')}. "
           f"Note: {_e(best.get('note', ''))}</p>"]
    if best.get("transfer"):
        moved = best["transfer"]
        line = describe_transfer(moved, moved.get("mjx_success"))
        out.append(f"<p>Its best seed's policy: {_e(line)}.</p>")
    if best.get("curves"):
        out.append(_img(figures.learning_curves(best), f"{run['name']} learning curves"))
    if best.get("curves_2x"):  # --fitness robust: the same seeds trained twice as long
        out.append("<h4>The same seeds trained at 2x the budget</h4>")
        out.append(_img(figures.learning_curves({"curves": best["curves_2x"]}),
                        f"{run['name']} learning curves at 2x the budget"))
    out.append("<h4>φ and R</h4><pre>" + _e(source(best)) + "</pre>")
    if parent is not None:
        out.append(f"<h4>Diff against its parent {_e(parent['id'])} "
                   f"(success {parent.get('fitness', 0):.3f})</h4>")
        out.append(diff_html(source(parent), source(best), parent["id"], best["id"]))
    return "\n".join(out)


def transfer_section(run: dict) -> str:
    """The candidates whose saved policy ``limen transfer`` rolled out; none: nothing."""
    moved = [r for r in run["records"] if r.get("transfer")]
    if not moved:
        return ""
    rows = [[_e(r["id"]), f"{r['fitness']:.3f}",
             "-" if r["transfer"].get("mjx_success") is None
             else f"{r['transfer']['mjx_success']:.3f}",
             f"<b>{r['transfer']['success']:.3f}</b>", r["transfer"]["episodes"],
             _e(r["transfer"].get("observe", "sim"))] for r in moved]
    return "<h3>Native MuJoCo transfer</h3>" + _table(
        ["candidate", "MJX success (mean of seeds)", "best seed's MJX", "native transfer",
         "episodes", "mode"], rows)


def run_section(run: dict) -> str:
    recs = run["records"]
    s = run["settings"]
    stats = run["archive"].stats()
    return "\n".join([
        f"<h2>Run {_e(run['name'])}</h2>",
        f"<p>Task {_e(s.get('task'))}, observe mode {_e(s.get('observe', 'sim'))} (what φ "
        f"reads: {'the robot sensors only' if s.get('observe') == 'robot' else 'the simulator state'}), "
        f"mutator {_e(s.get('mutator'))}, seed {_e(s.get('seed'))}, "
        f"budget overrides {_e(json.dumps(s.get('budget') or {}))}; archive "
        f"{stats['elites']}/{stats['cells']} cells, QD score {stats['qd_score']:.3f}.</p>",
        "<h3>Every candidate</h3>", _img(figures.fitness_by_iteration(recs),
                                         f"{run['name']} fitness by iteration"),
        "<h3>Archive</h3>", _img(figures.archive_heatmap(run["archive"]),
                                 f"{run['name']} archive"),
        "<h3>Time and cost per iteration</h3>", _img(figures.cost_and_time(recs),
                                                    f"{run['name']} cost and time"),
        "<h3>Hacking check</h3>", hacking_section(run),
        transfer_section(run),
        "<h3>Best interface</h3>", best_section(run)])


def ablation_section(data: dict) -> str:
    rows = [[_e(r["config"]), _e(r.get("best_id") or "-"),
             "-" if r.get("run_best") is None else f"{r['run_best']:.3f}",
             "-" if r.get("mean") is None else f"{r['mean']:.3f} ± {r['std']:.3f}",
             _e(", ".join(f"{x:.2f}" for x in r.get("per_seed") or []))] for r in data["rows"]]
    return "\n".join([
        "<h2>Ablation</h2>",
        f"<p>Task {_e(data['task'])}, mutator {_e(data['mutator'])}, {data['iterations']} "
        f"iterations per configuration; each configuration's best re-trained on "
        f"{data['retrain_seeds']} fresh seeds.</p>",
        _table(["configuration", "best", "success in its run", "re-trained mean ± std",
                "per seed"], rows),
        _img(figures.ablation_chart(data["rows"]), "ablation chart")])


def build(paths: list[str | Path]) -> str:
    """The page for these run directories; an ablation folder adds its table and its runs."""
    runs, ablations = [], []
    for p in paths:
        p = Path(p)
        if (p / "ablation.json").is_file():
            data = json.loads((p / "ablation.json").read_text())
            ablations.append(data)
            runs += [load_run(p / r["run"]) for r in data["rows"] if (p / r["run"]).is_dir()]
        else:
            runs.append(load_run(p))
    if not runs:
        raise ValueError("nothing to report: give run directories or an ablation folder")
    names = [r["name"] for r in runs]
    for run in runs:  # the same leaf name in two places: tell them apart
        if names.count(run["name"]) > 1:
            run["name"] = f"{run['path'].parent.name}/{run['name']}"
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>LIMEN report</title>", STYLE, "</head><body>",
             "<h1>LIMEN report</h1>", summary(runs),
             "<h3>Best success by iteration</h3>",
             _img(figures.best_so_far({r["name"]: r["records"] for r in runs}),
                  "best success by iteration")]
    parts += [ablation_section(a) for a in ablations]
    parts += [run_section(r) for r in runs]
    parts += [CHECK_FIGURES, "</body></html>"]
    return "\n".join(parts)


def write_report(paths: list[str | Path], out: str | Path) -> Path:
    from limen.core.store import atomic_write

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(out, build(paths))
    return out
