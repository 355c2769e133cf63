"""PNG plots of a bench grid in the manner of the paper's figures (matplotlib, Agg backend): completion raw vs safe
per method, raw diagnostics, Medium ablations, task-scale trend, the runtime breakdown of the full method, and the
stress sweep (safe completion and violations per 100 nodes against stress for every method, as the paper's
Fig. 3(c-d); one row of panels per scenario and hazard mode that holds more than one stress level). A plot is
drawn only when the grid holds its data."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from forestboard.evaluation.aggregate import cells, mean, std, values  # noqa: E402
from forestboard.evaluation.grid import ABLATION_SET, SCALE_ORDER, display, method_sort_key, split_cell  # noqa: E402

Rows = list[dict[str, Any]]
DIAGNOSTICS: tuple[tuple[str, str], ...] = (
    ("invalid", "Invalid"), ("lock_violations", "Lock viol."), ("duplicates", "Dup."), ("abandoned", "Aband."),
    ("disruption_events", "Disr. ev."),
)


def _ms(rows: Rows, key: str) -> tuple[float, float]:
    xs = values(rows, key)
    return (mean(xs) or 0.0, std(xs) or 0.0)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _panels(n: int, width: float = 5.2, height: float = 3.8) -> tuple[Any, list[Any]]:
    fig, axes = plt.subplots(1, n, figsize=(width * n, height), squeeze=False)
    return fig, list(axes[0])


def _stacked(n: int, widest: int, per_method: float) -> tuple[Any, list[Any]]:
    """One panel per scenario, stacked vertically, all with room for `widest` methods."""
    fig, axes = plt.subplots(n, 1, figsize=(max(5.0, per_method * widest + 2.0), 3.6 * n), squeeze=False)
    for ax in axes[:, 0]:
        ax.set_xlim(-0.6, widest - 0.4)
    return fig, list(axes[:, 0])


def completion(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    scenarios = [s for s in grid if len(grid[s]) >= 1]
    if not scenarios:
        return None
    fig, axes = _stacked(len(scenarios), max(len(grid[s]) for s in scenarios), 0.75)
    for ax, s in zip(axes, scenarios):
        methods = list(grid[s])
        xs = range(len(methods))
        for off, key, label, color in ((-0.2, "raw_completion", "raw", "#9ecae1"),
                                       (0.2, "safe_completion", "safe (audited)", "#08519c")):
            ms = [_ms(grid[s][m], key) for m in methods]
            ax.bar([x + off for x in xs], [m for m, _ in ms], 0.4, yerr=[e for _, e in ms], capsize=2,
                   label=label, color=color)
        ax.set_xticks(list(xs), [display(m) for m in methods], rotation=40, ha="right")
        ax.set_ylim(0, 1.08)
        ax.set_ylabel("completion (fraction of executable nodes)")
        n = sorted({len(r) for r in grid[s].values()})
        seeds = f"{n[0]} seed(s)" if len(n) == 1 else f"{n[0]}-{n[-1]} seeds"
        ax.set_title(f"{display(s)}: raw vs safe completion, {seeds} per method")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def diagnostics(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    scenarios = list(grid)
    if not scenarios:
        return None
    fig, axes = _stacked(len(scenarios), max(len(grid[s]) for s in scenarios), 0.85)
    colors = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#2ca02c")
    for ax, s in zip(axes, scenarios):
        methods = list(grid[s])
        w = 0.8 / len(DIAGNOSTICS)
        tallest = 0.0
        for i, ((key, label), c) in enumerate(zip(DIAGNOSTICS, colors)):
            ms = [_ms(grid[s][m], key) for m in methods]
            tallest = max([tallest, *(m for m, _ in ms)])
            ax.bar([x - 0.4 + w * (i + 0.5) for x in range(len(methods))], [m for m, _ in ms], w,
                   label=label, color=c)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylim(bottom=0, top=None if tallest > 0 else 1.0)
        if tallest == 0:  # nothing to draw: say so, on a plain 0..1 axis rather than an odd automatic tick
            ax.set_yticks([0, 1], ["0", "1"])
            ax.text((len(methods) - 1) / 2, 0.5, "0 on every run", ha="center", va="center", fontsize=10,
                    color="#555555")
        ax.set_xticks(range(len(methods)), [display(m) for m in methods], rotation=40, ha="right")
        ax.set_ylabel("events per run (mean, symlog)")
        ax.set_title(f"{display(s)}: raw diagnostics")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def ablations(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    med = grid.get("medium", {})
    methods = [m for m in med if m in ABLATION_SET]
    if len(methods) < 2:
        return None
    fig, axes = _panels(3, width=4.2, height=3.8)
    for ax, (key, label) in zip(axes, (("safe_completion", "(a) safe completion"), ("invalid", "(b) invalid commitments"),
                                       ("abandoned", "(c) abandoned nodes"))):
        ms = [_ms(med[m], key) for m in methods]
        colors = ["#08519c" if m == "ours" else "#969696" for m in methods]
        ax.bar(range(len(methods)), [m for m, _ in ms], yerr=[e for _, e in ms], capsize=2, color=colors)
        ax.set_xticks(range(len(methods)), [display(m) for m in methods], rotation=45, ha="right")
        ax.set_title(f"Medium ablation: {label}", fontsize=10)
        ax.set_ylim(bottom=0)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def task_scale(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    scales = [s for s in SCALE_ORDER if s in grid]
    methods = sorted({m for s in scales for m in grid[s]}, key=lambda m: list(grid[scales[0]]).index(m)
                     if m in grid[scales[0]] else 99)
    methods = [m for m in methods if sum(1 for s in scales if m in grid[s]) >= 2]
    if len(scales) < 2 or not methods:
        return None
    fig, axes = _panels(2, width=5.2)
    for ax, key, label in ((axes[0], "safe_completion", "safe completion"),
                           (axes[1], "decision_time_s", "decision time (s, log)")):
        for m in methods:
            pts = [(i, _ms(grid[s][m], key)[0]) for i, s in enumerate(scales) if m in grid[s]]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=display(m),
                    linewidth=2.2 if m == "ours" else 1.2)
        ax.set_xticks(range(len(scales)), [f"{display(s)}\n(n={max(len(r) for r in grid[s].values())})"
                                           for s in scales])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(0, 1.05)
    axes[1].set_yscale("log")
    axes[0].set_title("Observed task-scale trend (measured means only)", fontsize=10)
    axes[1].set_title("Governor decision time vs scale", fontsize=10)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def runtime(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    scales = [s for s in (*SCALE_ORDER, "factory") if "ours" in grid.get(s, {})]
    if not scales:
        return None
    parts: dict[str, list[float]] = {"verify": [], "ECT": [], "repair": [], "other": []}
    for s in scales:
        rs = grid[s]["ours"]
        v, e, r, t = (_ms(rs, k)[0] for k in ("t_verify", "t_ect", "t_repair", "t_decide"))
        for name, x in (("verify", v), ("ECT", e), ("repair", r), ("other", max(0.0, t - v - e - r))):
            parts[name].append(x)
    fig, axes = _panels(2, width=4.8)
    colors = {"verify": "#08519c", "ECT": "#6baed6", "repair": "#fd8d3c", "other": "#bdbdbd"}
    for ax, normed in ((axes[0], False), (axes[1], True)):
        bottom = [0.0] * len(scales)
        totals = [sum(parts[n][i] for n in parts) or 1.0 for i in range(len(scales))]
        for name, xs in parts.items():
            ys = [x / totals[i] for i, x in enumerate(xs)] if normed else xs
            ax.bar(range(len(scales)), ys, bottom=bottom, label=name, color=colors[name])
            bottom = [b + y for b, y in zip(bottom, ys)]
        ax.set_xticks(range(len(scales)), [display(s) for s in scales])
        ax.set_ylabel("share of decision time" if normed else "decision time per run (s, mean)")
        ax.set_title("Runtime breakdown (ours), " + ("shares" if normed else "seconds"), fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def stress_sweep(grid: dict[str, dict[str, Rows]], path: Path) -> Path | None:
    """Safe completion and violations per 100 against stress, per method, for every (scenario, hazard mode) whose
    cells hold more than one stress level."""
    groups: dict[tuple[str, str], dict[float, str]] = {}
    for c in grid:
        scenario, stress, hazards = split_cell(c)
        groups.setdefault((scenario, hazards), {})[stress] = c
    swept = [(k, dict(sorted(v.items()))) for k, v in groups.items() if len(v) > 1]
    if not swept:
        return None
    fig, axes = plt.subplots(len(swept), 2, figsize=(10.4, 3.8 * len(swept)), squeeze=False)
    for row, ((scenario, hazards), levels) in zip(axes, swept):
        # only the methods swept over more than one level: a single point is no curve
        methods = sorted({m for c in levels.values() for m in grid[c]
                          if sum(m in grid[x] for x in levels.values()) > 1}, key=method_sort_key)
        colours = plt.get_cmap("tab10")
        for ax, key, label in ((row[0], "safe_completion", "(c) safe completion"),
                               (row[1], "viol_per_100", "(d) violations per 100 nodes")):
            for m in methods:
                pts = [(x, _ms(grid[c][m], key)) for x, c in levels.items() if m in grid[c]]
                ax.errorbar([p[0] for p in pts], [p[1][0] for p in pts], yerr=[p[1][1] for p in pts], marker="o",
                            capsize=2, label=display(m), linewidth=2.2 if m == "ours" else 1.2,
                            color=colours(methods.index(m) % 10))
            ax.set_xlabel("stress")
            ax.set_title(f"{display(scenario)} ({hazards} hazards): {label}", fontsize=10)
            ax.set_ylim(bottom=0)
            ax.grid(alpha=0.3)
        row[0].set_ylim(0, 1.05)
        row[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


PLOTS = (("completion_raw_vs_safe.png", completion), ("diagnostics.png", diagnostics),
         ("ablations.png", ablations), ("task_scale.png", task_scale), ("runtime_breakdown.png", runtime),
         ("stress_sweep.png", stress_sweep))


def write_plots(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """Draw every plot the grid has data for into `out`; return the files written."""
    grid = cells(rows)
    written = []
    for name, draw in PLOTS:
        p = draw(grid, out / name)
        if p is not None:
            written.append(p)
    return written
