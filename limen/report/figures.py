"""The report's figures: matplotlib (Agg, no display) to base64 PNG strings."""

from __future__ import annotations

import base64
import io
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from limen.core.record import cost  # noqa: E402
from limen.report.display import _edges_labels  # noqa: E402
from limen.training.hacking import _mean  # noqa: E402

FAIL_MARKERS = {"mutate": "X", "syntax": "x", "policy": "P", "load": "v", "shape": "^",
                "jit": "<", "finite": ">", "compile": "D", "sandbox": "s"}


def png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def _iterations(ax, records) -> None:
    last = max((r["iteration"] for r in records), default=0)
    ax.set_xlim(-0.5, last + 0.5)  # whole iterations, even for a run of one
    if last <= 20:
        ax.set_xticks(range(last + 1))
    else:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("iteration")


def best_so_far(runs: dict[str, list[dict]]) -> str:
    """Best success after each iteration, one line per run."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for name, records in runs.items():
        best, xs, ys = None, [], []
        for r in sorted(records, key=lambda r: r["iteration"]):
            if r.get("ok"):
                best = r["fitness"] if best is None else max(best, r["fitness"])
            if best is not None:
                xs.append(r["iteration"])
                ys.append(best)
        ax.step(xs, ys, where="post", label=name, marker=".")
    ax.set(ylabel="best success so far", ylim=(-0.02, 1.02))
    _iterations(ax, [r for records in runs.values() for r in records])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return png(fig)


def fitness_by_iteration(records: list[dict]) -> str:
    """Every candidate's success; failures below the axis, one marker per failed stage."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    full = [r for r in records if r.get("ok") and r.get("stage") == "full"]
    cut = [r for r in records if r.get("ok") and r.get("stage") != "full"]
    ax.scatter([r["iteration"] for r in full], [r["fitness"] for r in full], label="full budget")
    ax.scatter([r["iteration"] for r in cut], [r["fitness"] for r in cut], marker="o",
               facecolors="none", edgecolors="tab:gray", label="stopped by the cascade")
    hacked = [r for r in full if (r.get("hacking") or {}).get("collapsed")]
    if hacked:
        ax.scatter([r["iteration"] for r in hacked], [r["fitness"] for r in hacked], s=160,
                   facecolors="none", edgecolors="tab:orange", label="success collapsed")
    failed = {}
    for r in records:
        if not r.get("ok"):
            failed.setdefault(r.get("stage") or "?", []).append(r["iteration"])
    for stage, its in sorted(failed.items()):
        ax.scatter(its, [-0.08] * len(its), color="tab:red", marker=FAIL_MARKERS.get(stage, "*"),
                   label=f"failed at {stage}")
    ax.axhline(0, color="black", lw=0.5)
    ax.set(ylabel="success (failures below 0)", ylim=(-0.15, 1.05))
    _iterations(ax, records)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1, 0.5))
    return png(fig)


def archive_heatmap(archive) -> str:
    """Best success per cell over observation dimension x reward AST nodes."""
    rows, cols = archive.shape
    grid = [[math.nan] * cols for _ in range(rows)]
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for (i, j), e in archive.cells.items():
        grid[i][j] = e["fitness"]
        ax.text(j, i, f"{e['fitness']:.2f}\n{e['id']}", ha="center", va="center", fontsize=7,
                color="white" if e["fitness"] < 0.6 else "black")
    im = ax.imshow(grid, cmap="viridis", vmin=0, vmax=1, origin="lower", aspect="auto")
    obs_labels = _edges_labels(archive.obs_edges)
    obs_labels[0] = f"1-{archive.obs_edges[0] - 1}"
    ax.set_xticks(range(cols), _edges_labels(archive.reward_edges), fontsize=8)
    ax.set_yticks(range(rows), obs_labels, fontsize=8)
    ax.set(xlabel="reward AST nodes", ylabel="observation dimension")
    fig.colorbar(im, ax=ax, label="success")
    return png(fig)


def cost_and_time(records: list[dict]) -> str:
    """Seconds per iteration (bars) and LLM cost per iteration (line, when any)."""
    fig, ax = plt.subplots(figsize=(7, 2.8))
    its = [r["iteration"] for r in records]
    ax.bar(its, [r.get("seconds") or (r.get("timings") or {}).get("total_s") or 0
                 for r in records], color="tab:blue", alpha=0.7)
    ax.set(ylabel="seconds")
    _iterations(ax, records)
    costs = [cost(r) for r in records]
    if any(costs):
        twin = ax.twinx()
        twin.plot(its, costs, color="tab:red", marker=".")
        twin.set_ylabel("LLM cost (USD)", color="tab:red")
    ax.grid(alpha=0.3, axis="y")
    return png(fig)


def learning_curves(record: dict) -> str:
    return png(learning_curves_figure(record))


def learning_curves_figure(record: dict):
    """Eval success per seed against steps and the mean training return (dashed); beside
    them the eval error per seed, where the task measures one (it moves before success)."""
    curves = record.get("curves") or []
    steps = [c.get("steps", i + 1) for i, c in enumerate(curves)]
    error = bool(curves) and all("eval_error" in c for c in curves)
    fig, axes = plt.subplots(1, 2 if error else 1, figsize=(11 if error else 7, 3.2),
                             squeeze=False)
    ax = axes[0][0]
    seeds = range(len(curves[0]["eval_success"]) if curves else 0)  # a list per seed
    for s in seeds:
        ax.plot(steps, [c["eval_success"][s] for c in curves], marker=".", label=f"seed {s}")
    ax.set(xlabel="environment steps per seed", ylabel="eval success", ylim=(-0.02, 1.02))
    ax.grid(alpha=0.3)
    if curves:
        twin = ax.twinx()
        twin.plot(steps, [_mean(c["train_return"]) for c in curves], "k--", lw=1)
        twin.set_ylabel("training return (mean, dashed)")
    ax.legend(fontsize=7, loc="upper left")
    if error:
        ax = axes[0][1]
        for s in seeds:
            ax.plot(steps, [c["eval_error"][s] for c in curves], marker=".", label=f"seed {s}")
        positive = all(c["eval_error"][s] > 0 for c in curves for s in seeds)
        ax.set(xlabel="environment steps per seed", ylabel="eval error (task's unit)",
               yscale="log" if positive else "linear")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def ablation_chart(rows: list[dict]) -> str:
    """Mean ± std success of each configuration's best, re-trained on fresh seeds."""
    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    names = [r["config"] for r in rows]
    means = [r["mean"] if r.get("mean") is not None else 0 for r in rows]
    stds = [r["std"] if r.get("std") is not None else 0 for r in rows]
    bars = ax.bar(names, means, yerr=stds, capsize=4,
                  color=plt.cm.tab10.colors[:len(rows)])
    for bar, m, s in zip(bars, means, stds):  # above the error bar
        ax.text(bar.get_x() + bar.get_width() / 2, m + s + 0.02, f"{m:.2f}", ha="center",
                fontsize=8)
    ax.set(ylabel="success (re-trained best)", ylim=(0, 1.15))
    ax.grid(alpha=0.3, axis="y")
    return png(fig)
