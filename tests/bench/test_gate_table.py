"""The gate-strength table (forestboard.evaluation.gate_table): the baselines under each gate setting beside ours,
ours' paired margin over each, and its share of the paper's margin; absent when the grid ran no gate variant."""

from __future__ import annotations

from typing import Any

from forestboard.evaluation.gate_table import gate_table


def row(method: str, seed: int, safe: float) -> dict[str, Any]:
    return {"scenario": "medium", "method": method, "seed": seed, "status": "ok", "safe_completion": safe,
            "invalid": 0, "lock_violations": 0}


def test_the_table_sets_each_setting_beside_ours_with_its_share_of_the_paper_margin() -> None:
    seeds = range(42, 48)
    rows = [row("ours", s, 0.95) for s in seeds] + [row("greedy", s, 0.95 - 0.01 * (s % 2)) for s in seeds]
    rows += [row("greedy-gate-none", s, 0.95 - 0.333 - 0.01 * (s % 2)) for s in seeds]
    lines = gate_table(rows)
    none = next(line for line in lines if "| Greedy | none |" in line)
    interval = next(line for line in lines if "| Greedy | interval |" in line)
    assert "+0.333" in none and "| 102% |" in none  # margin 0.338 of the paper's 0.921 - 0.588 = 0.333
    assert "| 2% |" in interval
    assert gate_table([r for r in rows if "-gate-" not in r["method"]]) == []


def test_too_few_seeds_show_no_interval() -> None:
    rows = [row("ours", 42, 0.9), row("random-gate-instant", 42, 0.8)]
    (line,) = [x for x in gate_table(rows) if "Random" in x]
    assert "1 seed(s): no interval" in line
