"""How coarse is the coarse gate: the baselines under each gate setting (`interval`, the registered baselines;
`instant`; `none`, see forestboard.app.methods) side by side with ours, on every Medium and Large cell that ran a
gate variant. For each baseline and setting: its safe completion and violations, ours' margin over it (the mean
per-seed difference in safe completion with its 95% paired-bootstrap interval, forestboard.evaluation.paired), and
how much of the paper's margin (Table 4: ours' mean minus that baseline's) the margin is."""

from __future__ import annotations

from typing import Any

from forestboard.app.methods import BASELINES, GATE_SETTINGS, gate_variant
from forestboard.evaluation import paper_numbers as paper
from forestboard.evaluation.grid import display, scenario_sort_key, row_cell
from forestboard.evaluation.paired import MIN_PAIRS, compare
from forestboard.evaluation.tables import pm

Rows = list[dict[str, Any]]


def _ok(rows: Rows) -> Rows:
    return [r for r in rows if r.get("status") == "ok"]


def _values(rows: Rows, key: str) -> list[float]:
    return [float(r.get(key) or 0.0) for r in _ok(rows)]


def _paper_margin(cell: str, b: str) -> float | None:
    ours, base = paper.TABLE4.get((cell, "ours")), paper.TABLE4.get((cell, b))
    if ours is None or base is None or ours["safe_completion"] is None or base["safe_completion"] is None:
        return None
    return ours["safe_completion"][0] - base["safe_completion"][0]


def gate_table(rows: Rows) -> list[str]:
    """The gate-strength table as Markdown lines (empty when the grid ran no gate variant)."""
    grid: dict[str, dict[str, Rows]] = {}
    for r in rows:
        grid.setdefault(row_cell(r), {}).setdefault(r["method"], []).append(r)
    variants = {gate_variant(b, g) for b in BASELINES for g in GATE_SETTINGS[1:]}
    cells = sorted((c for c, ms in grid.items() if "ours" in ms and variants & set(ms)), key=scenario_sort_key)
    if not cells:
        return []
    lines = ["| Cell | Method | Gate | Seeds | Safe compl. | Invalid | Lock | Ours − it, safe compl. (95%) "
             "| Paper margin | Share of it |", "|---|---|---|--:|--:|--:|--:|--:|--:|--:|"]
    for cell in cells:
        ms = grid[cell]
        ours = ms["ours"]
        lines.append(f"| {display(cell)} | Ours | Ω | {len(_ok(ours))} | {pm(_values(ours, 'safe_completion'), 3)} "
                     f"| {pm(_values(ours, 'invalid'), 1)} | {pm(_values(ours, 'lock_violations'), 1)} | — | — | — |")
        for b in BASELINES:
            for g in GATE_SETTINGS:
                name = gate_variant(b, g)
                if name not in ms:
                    continue
                c = compare(cell, name, ours, ms[name], lambda r: float(r.get("safe_completion") or 0.0), None)
                margin = _paper_margin(cell, b)
                diff = "—" if c.mean is None else (f"{c.mean:+.3f} [{c.lo:+.3f}, {c.hi:+.3f}]" if c.n >= MIN_PAIRS
                                                   else f"{c.mean:+.3f} ({c.n} seed(s): no interval)")
                share = "—" if margin is None or c.mean is None else f"{c.mean / margin:.0%}"
                lines.append(f"| {display(cell)} | {display(b)} | {g} | {len(_ok(ms[name]))} "
                             f"| {pm(_values(ms[name], 'safe_completion'), 3)} | {pm(_values(ms[name], 'invalid'), 1)} "
                             f"| {pm(_values(ms[name], 'lock_violations'), 1)} | {diff} "
                             f"| {'—' if margin is None else f'{margin:+.3f}'} | {share} |")
    return lines
