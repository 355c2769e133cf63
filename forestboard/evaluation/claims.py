"""The paper's claims, decided over a bench grid's rows by paired statistics (forestboard.evaluation.paired): each
claim is one or more paired comparisons (per-seed differences, their mean and 95% bootstrap interval), each
*reproduced*, *not distinguishable* or *contradicted*, and the claim takes the worst of its comparisons (or "not in
this grid"). The results page prints them and `bench --json` carries them as its "claims" list.

- A cell is a scenario with its stress/hazard suffix ("medium", "medium:sensed"); a claim about Medium and Large
  takes every cell whose scenario is one of them, each judged on its own, and needs both scales: a scale without
  the methods it compares is named as missing (the verdict is then over the scale present, and says so).
- Every row counts, failed ones too: a failed run of the method a claim is about is a failure of that claim.
- "On every run" claims (ours clean, noisy-agent clean, no other method disrupts) are exact: one broken or failed
  run contradicts them.
- Magnitude beside direction: each comparison carries the paper's difference of means for the same comparison
  (forestboard.evaluation.paper_numbers; a paper dash is 0) and ours / paper."""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Any

from forestboard.evaluation import paper_numbers as paper
from forestboard.evaluation.grid import display, method_sort_key, row_cell
from forestboard.evaluation.paired import (
    CONTRADICTED, NOT_DISTINGUISHABLE, NOT_IN_GRID, REPRODUCED, VERDICTS, Comparison, Value, combine, compare,
)

__all__ = ["CONTRADICTED", "NOT_DISTINGUISHABLE", "NOT_IN_GRID", "REPRODUCED", "claims", "claims_markdown"]

Rows = list[dict[str, Any]]
Grid = dict[str, dict[str, Rows]]
BASELINES: tuple[str, ...] = ("dart-dag", "lip-lp", "greedy", "random")
MAIN_SCALES: tuple[str, ...] = ("medium", "large")
CLEAN_KEYS: tuple[str, ...] = ("invalid_knowable", "lock_violations", "duplicates", "abandoned", "disruption_events")


def base(scenario: str) -> str:
    """The scenario of a cell name: the part before a stress ('@') or hazard-mode (':') suffix."""
    return re.split(r"[@:]", scenario, maxsplit=1)[0]


def count(row: dict[str, Any], key: str) -> float:
    v = row.get(key)
    if v is None and key == "invalid_knowable":
        v = row.get("invalid")  # a row from before the knowable/unforeseeable split
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


def _sum(*keys: str) -> Value:
    return lambda r: sum(count(r, k) for k in keys)


def all_cells(rows: Rows) -> Grid:
    """Every row (failed ones too) grouped cell -> method."""
    out: Grid = {}
    for r in rows:
        out.setdefault(row_cell(r), {}).setdefault(r["method"], []).append(r)
    return out


def _paper_mean(cell: str, m: str, keys: Sequence[str]) -> float | None:
    """The paper's mean of `keys` summed for method `m` on a plain cell, or None when the paper has no such row."""
    if cell != base(cell):
        return None
    table = paper.TABLE3.get(m) if cell == "factory" else paper.TABLE4.get((cell, m)) or (
        paper.TABLE5.get(m) if cell == "medium" else None)
    if table is None or any(k not in table for k in keys):
        return None
    return sum((table[k] or (0.0, 0.0))[0] for k in keys)


def _paper_diff(cell: str, a: str, b: str, keys: Sequence[str], scale_a: float = 1.0) -> float | None:
    pa, pb = _paper_mean(cell, a, keys), _paper_mean(cell, b, keys)
    return None if pa is None or pb is None else scale_a * pa - pb


Spec = tuple[str, str, Sequence[str], float]  # (claim's side, other side, summed keys, factor on the claim's side)


def _paired(grid: Grid, specs: Sequence[Spec], scales: Sequence[str] | None) -> tuple[list[Comparison], list[str]]:
    """The comparisons of `specs` in every cell holding both methods (on `scales` only if given), and the scales
    that hold none."""
    found: list[Comparison] = []
    for cell, ms in grid.items():
        if scales is not None and base(cell) not in scales:
            continue
        for a, b, keys, k in specs:
            if a in ms and b in ms:
                def value(r: dict[str, Any], keys: Sequence[str] = keys) -> float:
                    return sum(count(r, key) for key in keys)
                subject = [{**r, "_v": k * value(r)} for r in ms[a]]
                label = f"{'' if k == 1 else f'{k:g} × '}{display(a)} − {display(b)}, {' + '.join(keys)}"
                found.append(compare(cell, label, subject, ms[b], lambda r: r["_v"] if "_v" in r else value(r),
                                     _paper_diff(cell, a, b, keys, k)))
    missing = [s for s in scales or () if not any(base(c.cell) == s for c in found)]
    return found, missing


def _exact(cid: str, text: str, runs: Rows, broken: Callable[[dict[str, Any]], str]) -> dict[str, Any]:
    """An "on every run" claim: contradicted by one broken or failed run."""
    if not runs:
        return _claim(cid, text, NOT_IN_GRID, "no run in this grid", [], [])
    bad = []
    for r in sorted(runs, key=lambda r: (row_cell(r), r["seed"], method_sort_key(r["method"]))):
        why = "failed" if r.get("status") != "ok" else broken(r)
        if why:
            bad.append(f"{row_cell(r)} seed {r['seed']} {r['method']}: {why}")
    numbers = f"{len(runs) - len(bad)} of {len(runs)} run(s) hold it" + ("; broken by " + "; ".join(bad) if bad else "")
    return _claim(cid, text, CONTRADICTED if bad else REPRODUCED, numbers, [], [])


def _claim(cid: str, text: str, verdict: str, numbers: str, comps: Sequence[Comparison], missing: Sequence[str]
           ) -> dict[str, Any]:
    return {"id": cid, "claim": text, "verdict": verdict, "numbers": numbers, "missing": list(missing),
            "comparisons": [c.as_dict() for c in comps]}


def _decided(cid: str, text: str, grid: Grid, specs: Sequence[Spec], scales: Sequence[str] | None,
             extra: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    comps, missing = _paired(grid, specs, scales)
    verdicts = [c.verdict for c in comps] + [e["verdict"] for e in extra if e["verdict"] != NOT_IN_GRID]
    if not comps:
        return _claim(cid, text, NOT_IN_GRID, "no cell holds the methods it compares", [], [])
    numbers = "; ".join([c.text() for c in comps] + [e["numbers"] for e in extra])
    return _claim(cid, text, combine(verdicts), numbers, comps, missing)


def _clean(r: dict[str, Any], keys: Sequence[str] = CLEAN_KEYS) -> str:
    return ", ".join(f"{k} {count(r, k):g}" for k in keys if count(r, k) > 0)


def _claims(rows: Rows) -> list[dict[str, Any]]:
    grid = all_cells(rows)

    def runs(m: str) -> Rows:
        return [r for ms in grid.values() for r in ms.get(m, [])]

    others = [r for ms in grid.values() for m, rs in ms.items() if m != "global-repair" for r in rs]
    sg = "safe_completion"
    return [
        _exact("ours-clean", "ours has zero knowable invalid, lock, duplicate, abandoned and disruption events on "
               "every run", runs("ours"), _clean),
        _decided("static-graph-stalls", "static graph stalls: its safe completion is at most half of ours",
                 grid, [("ours", "static-graph", (sg,), 0.5)], None),
        _decided("flat-bb-conflicts", "flat-BB shows duplicates and lock conflicts ours does not (Medium and "
                 "Large)", grid, [("flat-bb", "ours", ("duplicates",), 1.0),
                                  ("flat-bb", "ours", ("lock_violations",), 1.0)], MAIN_SCALES),
        _decided("only-global-disrupts", "global repair is the only variant with disruption events", grid,
                 [("global-repair", "ours", ("disruption_events",), 1.0)], None,
                 [_exact("", "", [r for r in others if r.get("status") == "ok"],
                         lambda r: _clean(r, ("disruption_events",)))] if others else []),
        _decided("no-repair-abandons", "without structural repair work is abandoned where ours abandons none "
                 "(Medium and Large)", grid, [("no-structural-repair", "ours", ("abandoned",), 1.0)], MAIN_SCALES),
        _decided("ours-safest", "ours' safe completion is above every baseline's on Medium and Large (per "
                 "scenario and hazard mode)", grid, [("ours", b, (sg,), 1.0) for b in BASELINES], MAIN_SCALES),
        _decided("no-verifier-violates", "no-verifier has invalid/lock violations ours does not (Medium and Large)",
                 grid, [("no-verifier", "ours", ("invalid", "lock_violations"), 1.0)], MAIN_SCALES),
        _decided("noisy-stopped", "noisy-agent commits none of its wrong proposals and noisy-agent-unverified does "
                 "(judged by their invalid/lock events)", grid,
                 [("noisy-agent-unverified", "noisy-agent", ("invalid", "lock_violations"), 1.0)], None,
                 [_exact("", "", runs("noisy-agent"),
                         lambda r: _clean(r, ("invalid_knowable", "lock_violations", "duplicates")))]),
        _decided("risk-matters", "the risk term matters: ours' safe completion is above no-risk-cost's (Medium "
                 "and Large)", grid, [("ours", "no-risk-cost", (sg,), 1.0)], MAIN_SCALES),
    ]


def claims(rows: Rows) -> list[dict[str, Any]]:
    """Every claim decided over the rows: {id, claim, verdict, numbers, missing, comparisons}, in the paper's
    order."""
    return _claims(rows)


def claims_markdown(rows: Rows) -> list[str]:
    """The claims as a Markdown list, each comparison on its own line, with a one-line tally."""
    found = claims(rows)
    tally = {v: sum(c["verdict"] == v for c in found) for v in VERDICTS}
    lines = ["### The paper's claims, one by one", "",
             ", ".join(f"{n} {v}" for v, n in tally.items()) + ". Each comparison is the per-seed difference "
             "(the claimed direction positive), its mean and 95% paired-bootstrap interval, the verdict, and the "
             "paper's difference of means with ours / paper (how each is decided: forestboard/evaluation/claims.py "
             "and paired.py).", ""]
    for c in found:
        lines.append(f"- **{c['verdict']}** — {c['claim']}" + (
            f" (**{display(' and '.join(c['missing']))} missing**)" if c["missing"] else ""))
        for part in c["numbers"].split("; "):
            lines.append(f"  - {part}")
    return lines
