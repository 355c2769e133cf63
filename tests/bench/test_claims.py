"""The paper's claims checked over bench rows (forestboard.evaluation.claims), from rows made by hand: each claim is
shown reproduced by one grid and not reproduced by another, and a grid without its methods says "not in this
grid". Cell names with a stress or hazard suffix ("medium@0.5", "medium:sensed") are judged as their scenario."""

from __future__ import annotations

from typing import Any

import pytest

from forestboard.evaluation.claims import NOT_IN_GRID, NOT_REPRODUCED, REPRODUCED, base, claims, claims_markdown

ZERO = dict(safe_completion=1.0, invalid=0, invalid_knowable=0, invalid_unforeseeable=0, lock_violations=0,
            duplicates=0, abandoned=0, disruption_events=0, viol_per_100=0.0)


def row(scenario: str, method: str, seed: int = 42, **kw: Any) -> dict[str, Any]:
    return {"scenario": scenario, "method": method, "seed": seed, "status": "ok", **ZERO, **kw}


def verdicts(rows: list[dict[str, Any]]) -> dict[str, str]:
    return {c["id"]: c["verdict"] for c in claims(rows)}


def numbers(rows: list[dict[str, Any]], cid: str) -> str:
    return next(c["numbers"] for c in claims(rows) if c["id"] == cid)


# a grid in which every claim holds, on two hazard modes of Medium and on Large
GOOD = [
    *(row(s, "ours", seed) for s in ("medium", "medium:sensed", "large") for seed in (42, 43)),
    row("factory", "ours"),
    row("factory", "static-graph", safe_completion=0.2), row("medium", "static-graph", safe_completion=0.05),
    row("medium", "flat-bb", safe_completion=0.8, duplicates=3, lock_violations=1, invalid=3, invalid_knowable=3),
    row("large", "flat-bb", safe_completion=0.8, duplicates=5, lock_violations=2),
    row("medium", "global-repair", safe_completion=0.6, disruption_events=40),
    row("medium", "no-structural-repair", safe_completion=0.6, abandoned=12),
    row("factory", "no-structural-repair"),  # factory is not judged for the Medium-ablation claims
    *(row(s, b, safe_completion=0.7, invalid=20) for s in ("medium", "medium:sensed", "large")
      for b in ("greedy", "dart-dag")),
    row("medium", "no-verifier", invalid=9, lock_violations=2),
    row("medium", "noisy-agent"), row("medium", "noisy-agent-unverified", invalid=7, lock_violations=1),
    row("medium", "no-risk-cost", safe_completion=0.95, viol_per_100=0.0),
]


def test_every_claim_is_reproduced_by_a_grid_where_it_holds() -> None:
    assert set(verdicts(GOOD).values()) == {REPRODUCED}, claims(GOOD)
    assert "medium:sensed: ours 1.000, best baseline" in numbers(GOOD, "ours-safest")
    assert "+0.050" in numbers(GOOD, "risk-matters")


@pytest.mark.parametrize("cid, spoil", [
    ("ours-clean", row("large@0.5", "ours", 44, invalid_knowable=1, lock_violations=2)),
    ("ours-clean", row("medium", "ours", 45, duplicates=1)),
    ("static-graph-stalls", row("factory", "static-graph", 43, safe_completion=1.0)),
    ("flat-bb-conflicts", row("large", "flat-bb", 43, duplicates=-5)),  # the cell's mean duplicates become 0
    ("only-global-disrupts", row("medium", "no-verifier", 43, disruption_events=2)),
    ("no-repair-abandons", row("large", "no-structural-repair")),
    ("ours-safest", row("medium:sensed", "ours", 44, safe_completion=0.0)),  # ours' mean 0.667 < 0.7
    ("no-verifier-violates", row("large", "no-verifier")),
    ("noisy-stopped", row("medium", "noisy-agent", 43, invalid_knowable=1, invalid=1)),
    ("noisy-stopped", row("large", "noisy-agent-unverified")),
    ("risk-matters", row("large", "no-risk-cost", safe_completion=1.0)),
])
def test_each_claim_is_not_reproduced_when_a_run_or_cell_breaks_it(cid: str, spoil: dict[str, Any]) -> None:
    rows = [*GOOD, spoil]
    if spoil["method"] == "noisy-agent-unverified":  # a Large cell where both ran, the unverified one clean
        rows.append(row("large", "noisy-agent"))
    got = verdicts(rows)
    assert got[cid] == NOT_REPRODUCED, numbers(rows, cid)
    assert {k: v for k, v in got.items() if k != cid} == {k: REPRODUCED for k in got if k != cid}


def test_the_runs_that_break_ours_clean_are_listed_with_their_counts() -> None:
    rows = [*GOOD, row("large@0.5", "ours", 44, invalid_knowable=1, lock_violations=2)]
    text = numbers(rows, "ours-clean")
    assert "7 of 8 run(s) clean" in text
    assert "large@0.5 seed 44: invalid_knowable 1, lock_violations 2" in text


def test_a_grid_without_the_methods_says_not_in_this_grid() -> None:
    rows = [row("factory", "ours"), row("factory", "greedy", safe_completion=0.5)]
    got = verdicts(rows)
    assert got.pop("ours-clean") == REPRODUCED
    assert set(got.values()) == {NOT_IN_GRID}, got


def test_failed_rows_are_left_out_and_the_markdown_tallies_the_verdicts() -> None:
    rows = [row("medium", "ours"), {**row("medium", "ours", 43, invalid_knowable=4), "status": "failed"}]
    assert verdicts(rows)["ours-clean"] == REPRODUCED
    md = claims_markdown(rows)
    assert md[2].startswith("1 reproduced, 0 not reproduced, 8 not in this grid")
    assert any(line.startswith("- **reproduced** — ours has zero knowable invalid") for line in md)


def test_a_cell_name_is_judged_by_its_scenario() -> None:
    assert [base(s) for s in ("medium", "medium:sensed", "factory@0.5", "large@0.25:sensed")] == [
        "medium", "medium", "factory", "large"]
