"""The paper's claims, checked one by one over a bench grid's rows: each is "reproduced", "not reproduced" or
"not in this grid", with the numbers that decide it. The results page prints them beside the side-by-side tables
and `bench --json` carries them as its "claims" list.

A cell is a (scenario, method) pair of ok rows; a cell name may carry a stress or hazard suffix ("factory@0.5",
"medium:sensed"), and a claim about a scale ("on Medium and Large") takes every cell whose name before '@' or ':'
is that scale, each judged on its own. Decisions:

- counts are per run for "on every run" claims and means over a cell's runs for comparisons;
- "static graph stalls": its mean safe completion is at most half of ours in every cell where both ran;
- the ablation claims the paper makes on its Medium ablation (no structural repair, no verifier, no risk cost) and
  the flat-blackboard and baseline claims are judged on the Medium and Large cells; the others on every cell;
- "noisy-agent commits none of its wrong proposals": the rows do not name which commitments were the agent's
  wrong ones, so the claim is judged on what they would cause: noisy-agent has no knowable invalid, lock or
  duplicate event on any run, and noisy-agent-unverified has more invalid + lock events than noisy-agent in
  every cell where both ran;
- "the risk term matters": reproduced only if ours is better than no-risk-cost in every shared cell (higher mean
  safe completion, or equal and fewer violations per 100 nodes); the difference is printed either way."""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Any

from forestboard.evaluation.grid import cells, display, mean, method_sort_key, row_cell, values

Rows = list[dict[str, Any]]
Grid = dict[str, dict[str, Rows]]
REPRODUCED, NOT_REPRODUCED, NOT_IN_GRID = "reproduced", "not reproduced", "not in this grid"
BASELINES: tuple[str, ...] = ("dart-dag", "lip-lp", "greedy", "random")
MAIN_SCALES: tuple[str, ...] = ("medium", "large")
CLEAN_KEYS: tuple[str, ...] = ("invalid_knowable", "lock_violations", "duplicates", "abandoned", "disruption_events")


def base(scenario: str) -> str:
    """The scenario of a cell name: the part before a stress ('@') or hazard-mode (':') suffix."""
    return re.split(r"[@:]", scenario, maxsplit=1)[0]


def _m(rows: Rows, key: str) -> float:
    return mean(values(rows, key)) or 0.0


def _viol(rows: Rows, *keys: str) -> float:
    return sum(_m(rows, k) for k in keys)


def _count(row: dict[str, Any], key: str) -> float:
    v = row.get(key)
    if v is None and key == "invalid_knowable":
        v = row.get("invalid")  # a row from before the knowable/unforeseeable split
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0.0


def _pairs(grid: Grid, a: str, b: str, scales: Sequence[str] | None = None) -> list[tuple[str, Rows, Rows]]:
    """(cell, rows of a, rows of b) for every scenario cell where both methods ran (on `scales` only if given)."""
    return [(s, ms[a], ms[b]) for s, ms in grid.items()
            if a in ms and b in ms and (scales is None or base(s) in scales)]


def _claim(cid: str, text: str, verdict: str, numbers: str) -> dict[str, str]:
    return {"id": cid, "claim": text, "verdict": verdict, "numbers": numbers}


def _every(cases: list[tuple[str, bool]]) -> str:
    if not cases:
        return NOT_IN_GRID
    return REPRODUCED if all(ok for _, ok in cases) else NOT_REPRODUCED


def _runs(rows: Rows) -> str:
    return f"{len(rows)} run(s)"


def ours_clean(grid: Grid) -> dict[str, str]:
    text = "ours has zero knowable invalid, lock, duplicate, abandoned and disruption events on every run"
    rows = [r for ms in grid.values() for r in ms.get("ours", [])]
    if not rows:
        return _claim("ours-clean", text, NOT_IN_GRID, "no run of ours")
    broken = []
    for r in sorted(rows, key=lambda r: (r["scenario"], r["seed"])):
        bad = [f"{k} {_count(r, k):g}" for k in CLEAN_KEYS if _count(r, k) > 0]
        if bad:
            broken.append(f"{row_cell(r)} seed {r['seed']}: {', '.join(bad)}")
    numbers = f"{len(rows) - len(broken)} of {_runs(rows)} clean"
    if broken:
        numbers += "; broken by " + "; ".join(broken)
    return _claim("ours-clean", text, NOT_REPRODUCED if broken else REPRODUCED, numbers)


def static_graph_stalls(grid: Grid) -> dict[str, str]:
    text = "static graph stalls: its safe completion is far below ours (at most half) on every scenario it ran"
    cases, parts = [], []
    for s, sg, ours in _pairs(grid, "static-graph", "ours"):
        a, b = _m(sg, "safe_completion"), _m(ours, "safe_completion")
        cases.append((s, a <= 0.5 * b and b > 0))
        parts.append(f"{s}: {a:.3f} vs ours {b:.3f}")
    return _claim("static-graph-stalls", text, _every(cases), "; ".join(parts) or "static-graph and ours never "
                  "share a cell")


def flat_bb_conflicts(grid: Grid) -> dict[str, str]:
    text = "flat-BB shows duplicates and lock conflicts (means > 0 on Medium and Large)"
    cases, parts = [], []
    for s, ms in grid.items():
        if base(s) in MAIN_SCALES and "flat-bb" in ms:
            dup, lock = _m(ms["flat-bb"], "duplicates"), _m(ms["flat-bb"], "lock_violations")
            cases.append((s, dup > 0 and lock > 0))
            parts.append(f"{s}: duplicates {dup:.1f}, lock {lock:.1f} ({_runs(ms['flat-bb'])})")
    return _claim("flat-bb-conflicts", text, _every(cases), "; ".join(parts) or "no Medium/Large flat-bb cell")


def only_global_disrupts(grid: Grid) -> dict[str, str]:
    text = "global repair is the only variant with disruption events"
    glob = [r for ms in grid.values() for r in ms.get("global-repair", [])]
    if not glob:
        return _claim("only-global-disrupts", text, NOT_IN_GRID, "no run of global-repair")
    total = sum(_count(r, "disruption_events") for r in glob)
    others: dict[str, float] = {}
    for ms in grid.values():
        for m, rows in ms.items():
            if m != "global-repair":
                n = sum(_count(r, "disruption_events") for r in rows)
                if n:
                    others[m] = others.get(m, 0.0) + n
    numbers = f"global-repair {total:g} disruption events over {_runs(glob)}; " + (
        "other methods: " + ", ".join(f"{m} {n:g}" for m, n in sorted(others.items(), key=lambda kv:
                                                                       method_sort_key(kv[0])))
        if others else "no other method has any")
    return _claim("only-global-disrupts", text, REPRODUCED if total > 0 and not others else NOT_REPRODUCED, numbers)


def no_repair_abandons(grid: Grid) -> dict[str, str]:
    text = "without structural repair work is abandoned (abandoned > 0 where ours has 0), Medium and Large"
    cases, parts = [], []
    for s, nsr, ours in _pairs(grid, "no-structural-repair", "ours", MAIN_SCALES):
        a, b = _m(nsr, "abandoned"), _m(ours, "abandoned")
        cases.append((s, a > 0 and b == 0))
        parts.append(f"{s}: abandoned {a:.1f} vs ours {b:.1f}")
    return _claim("no-repair-abandons", text, _every(cases), "; ".join(parts) or "no Medium/Large cell with both "
                  "no-structural-repair and ours")


def ours_safest(grid: Grid) -> dict[str, str]:
    text = "ours' safe completion >= every baseline's on Medium and Large (per scenario and hazard mode, means)"
    cases, parts = [], []
    for s, ms in grid.items():
        present = [b for b in BASELINES if b in ms]
        if base(s) not in MAIN_SCALES or "ours" not in ms or not present:
            continue
        ours = _m(ms["ours"], "safe_completion")
        best = max(present, key=lambda b: _m(ms[b], "safe_completion"))
        top = _m(ms[best], "safe_completion")
        cases.append((s, ours >= top))
        parts.append(f"{s}: ours {ours:.3f}, best baseline {display(best)} {top:.3f}")
    return _claim("ours-safest", text, _every(cases), "; ".join(parts) or "no Medium/Large cell with ours and a "
                  "baseline")


def no_verifier_violates(grid: Grid) -> dict[str, str]:
    text = "no-verifier has invalid/lock violations ours does not (Medium and Large)"
    cases, parts = [], []
    for s, nv, ours in _pairs(grid, "no-verifier", "ours", MAIN_SCALES):
        a, b = _viol(nv, "invalid", "lock_violations"), _viol(ours, "invalid", "lock_violations")
        cases.append((s, a > b))
        parts.append(f"{s}: invalid + lock {a:.1f} vs ours {b:.1f}")
    return _claim("no-verifier-violates", text, _every(cases), "; ".join(parts) or "no Medium/Large cell with both "
                  "no-verifier and ours")


def noisy_stopped(grid: Grid) -> dict[str, str]:
    text = ("noisy-agent commits none of its wrong proposals and noisy-agent-unverified does (judged by their "
            "invalid/lock events)")
    noisy = [r for ms in grid.values() for r in ms.get("noisy-agent", [])]
    pairs = _pairs(grid, "noisy-agent-unverified", "noisy-agent")
    if not noisy or not pairs:
        return _claim("noisy-stopped", text, NOT_IN_GRID, "noisy-agent and noisy-agent-unverified never share a cell")
    dirty = [f"{row_cell(r)} seed {r['seed']}" for r in noisy
             if any(_count(r, k) > 0 for k in ("invalid_knowable", "lock_violations", "duplicates"))]
    cases = [(s, _viol(u, "invalid", "lock_violations") > _viol(n, "invalid", "lock_violations"))
             for s, u, n in pairs]
    parts = [f"{s}: unverified invalid + lock {_viol(u, 'invalid', 'lock_violations'):.1f} vs verified "
             f"{_viol(n, 'invalid', 'lock_violations'):.1f}" for s, u, n in pairs]
    parts.append(f"noisy-agent runs with knowable invalid/lock/duplicate: {', '.join(dirty) or 'none'} "
                 f"(of {_runs(noisy)})")
    verdict = REPRODUCED if not dirty and all(ok for _, ok in cases) else NOT_REPRODUCED
    return _claim("noisy-stopped", text, verdict, "; ".join(parts))


def risk_matters(grid: Grid) -> dict[str, str]:
    text = "the risk term matters: ours is better than no-risk-cost (Medium and Large)"
    cases, parts = [], []
    for s, nr, ours in _pairs(grid, "no-risk-cost", "ours", MAIN_SCALES):
        ds = _m(ours, "safe_completion") - _m(nr, "safe_completion")
        dv = _m(ours, "viol_per_100") - _m(nr, "viol_per_100")
        cases.append((s, ds > 1e-9 or (abs(ds) <= 1e-9 and dv < -1e-9)))
        parts.append(f"{s}: safe completion ours - no-risk-cost {ds:+.3f}, viol./100 {dv:+.2f}")
    return _claim("risk-matters", text, _every(cases), "; ".join(parts) or "no Medium/Large cell with both "
                  "no-risk-cost and ours")


CLAIMS: tuple[Callable[[Grid], dict[str, str]], ...] = (
    ours_clean, static_graph_stalls, flat_bb_conflicts, only_global_disrupts, no_repair_abandons, ours_safest,
    no_verifier_violates, noisy_stopped, risk_matters,
)


def claims(rows: Rows) -> list[dict[str, str]]:
    """Every claim checked over the ok rows: {id, claim, verdict, numbers}, in the paper's order."""
    grid = cells(rows)
    return [check(grid) for check in CLAIMS]


def claims_markdown(rows: Rows) -> list[str]:
    """The claims as a Markdown list with a one-line tally."""
    found = claims(rows)
    tally = {v: sum(c["verdict"] == v for c in found) for v in (REPRODUCED, NOT_REPRODUCED, NOT_IN_GRID)}
    lines = ["### The paper's claims, one by one", "",
             f"{tally[REPRODUCED]} reproduced, {tally[NOT_REPRODUCED]} not reproduced, {tally[NOT_IN_GRID]} not in "
             "this grid (how each is decided: forestboard/evaluation/claims.py).", ""]
    lines += [f"- **{c['verdict']}** — {c['claim']}: {c['numbers']}" for c in found]
    return lines
