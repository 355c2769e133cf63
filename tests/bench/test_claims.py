"""The paper's claims decided by paired statistics over bench rows (forestboard.evaluation.claims, paired), from rows
made by hand: a grid where every claim holds on every seed reproduces each; the same grid with a claim's
difference reversed contradicts it, and with the difference gone (noise around zero) makes it not distinguishable;
a failed run counts against the claim it belongs to; a claim about Medium and Large names the scale it lacks."""

from __future__ import annotations

import math
from typing import Any

import pytest

from forestboard.evaluation.claims import (
    CONTRADICTED, NOT_DISTINGUISHABLE, NOT_IN_GRID, REPRODUCED, base, claims, claims_markdown,
)
from forestboard.evaluation.paired import BOOT_N, MIN_PAIRS, compare, interval

ZERO = dict(safe_completion=1.0, invalid=0, invalid_knowable=0, invalid_unforeseeable=0, lock_violations=0,
            duplicates=0, abandoned=0, disruption_events=0, viol_per_100=0.0)
SEEDS = range(42, 48)


def row(scenario: str, method: str, seed: int = 42, **kw: Any) -> dict[str, Any]:
    return {"scenario": scenario, "method": method, "seed": seed, "status": "ok", **ZERO, **kw}


def seeded(scenario: str, method: str, **kw: Any) -> list[dict[str, Any]]:
    """The same row on every seed, each value nudged a little by the seed (so the differences are not constant)."""
    return [row(scenario, method, s, **{k: v + 0.001 * (s % 3) if isinstance(v, float) else v for k, v in kw.items()})
            for s in SEEDS]


def good() -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for s in ("medium", "large"):
        rows += seeded(s, "ours", safe_completion=0.95)
        rows += seeded(s, "flat-bb", safe_completion=0.8, duplicates=3, lock_violations=1)
        rows += seeded(s, "no-structural-repair", safe_completion=0.6, abandoned=12)
        rows += seeded(s, "no-verifier", invalid=9, lock_violations=2, safe_completion=0.9)
        rows += seeded(s, "no-risk-cost", safe_completion=0.9)
        rows += seeded(s, "static-graph", safe_completion=0.05)
        rows += seeded(s, "global-repair", safe_completion=0.6, disruption_events=40)
        rows += seeded(s, "noisy-agent", safe_completion=0.9)
        rows += seeded(s, "noisy-agent-unverified", invalid=7, lock_violations=1, safe_completion=0.8)
        for b in ("greedy", "dart-dag", "lip-lp", "random"):
            rows += seeded(s, b, safe_completion=0.7, invalid=20)
    return rows


def verdicts(rows: list[dict[str, Any]]) -> dict[str, str]:
    return {c["id"]: c["verdict"] for c in claims(rows)}


def claim(rows: list[dict[str, Any]], cid: str) -> dict[str, Any]:
    return next(c for c in claims(rows) if c["id"] == cid)


def test_every_claim_is_reproduced_by_a_grid_where_it_holds_on_every_seed() -> None:
    got = verdicts(good())
    assert set(got.values()) == {REPRODUCED}, got
    safest = claim(good(), "ours-safest")
    assert len(safest["comparisons"]) == 8 and not safest["missing"]  # 4 baselines x Medium, Large
    c = next(c for c in safest["comparisons"] if c["cell"] == "medium" and "Greedy" in c["comparison"])
    assert math.isclose(c["mean"], 0.25, abs_tol=1e-9) and c["lo"] > 0 and c["n"] == len(SEEDS)
    assert math.isclose(c["paper"], 0.921 - 0.588, abs_tol=1e-9)  # Table 4, Medium: ours vs Greedy
    assert math.isclose(c["ratio"], 0.25 / (0.921 - 0.588), abs_tol=1e-9)


def _set(rows: list[dict[str, Any]], scenario: str, method: str, **kw: Any) -> list[dict[str, Any]]:
    return [{**r, **kw} if (r["scenario"], r["method"]) == (scenario, method) else r for r in rows]


@pytest.mark.parametrize("cid, scenario, method, reversed_, equal", [
    ("ours-safest", "large", "greedy", dict(safe_completion=0.99), dict(safe_completion=0.95)),
    ("no-repair-abandons", "medium", "no-structural-repair", dict(abandoned=-3), dict(abandoned=0)),
    ("no-verifier-violates", "large", "no-verifier", dict(invalid=-5, lock_violations=0),
     dict(invalid=0, lock_violations=0)),
    ("risk-matters", "medium", "no-risk-cost", dict(safe_completion=0.99), dict(safe_completion=0.95)),
    ("static-graph-stalls", "medium", "static-graph", dict(safe_completion=0.9), dict(safe_completion=0.475)),
])
def test_a_reversed_difference_contradicts_and_a_vanished_one_is_not_distinguishable(
        cid: str, scenario: str, method: str, reversed_: dict[str, Any], equal: dict[str, Any]) -> None:
    assert verdicts(_set(good(), scenario, method, **reversed_))[cid] == CONTRADICTED
    # the difference gone: +-0.01 (or +-1 event) around zero, seed by seed
    noisy = [{**r, **{k: v + (0.01 if isinstance(v, float) else 1) * (1 if r["seed"] % 2 else -1)
                      for k, v in equal.items()}} if (r["scenario"], r["method"]) == (scenario, method) else r
             for r in good()]
    got = verdicts(noisy)
    assert got[cid] == NOT_DISTINGUISHABLE, claim(noisy, cid)["numbers"]
    assert {k: v for k, v in got.items() if k != cid} == {k: REPRODUCED for k in got if k != cid}


def test_a_failed_run_counts_against_its_claim_and_a_failed_other_side_is_left_out() -> None:
    rows = _set(good(), "medium", "ours", status="ok")
    rows = [{**r, "status": "failed"} if (r["scenario"], r["method"], r["seed"]) == ("medium", "ours", 44) else r
            for r in rows]
    got = verdicts(rows)
    assert got["ours-clean"] == CONTRADICTED and got["ours-safest"] == CONTRADICTED
    assert "medium seed 44 ours: failed" in claim(rows, "ours-clean")["numbers"]
    # a failed baseline run does not count against ours: its seed is left out of the pairing, and listed
    rows = [{**r, "status": "failed"} if (r["scenario"], r["method"], r["seed"]) == ("large", "greedy", 45) else r
            for r in good()]
    c = claim(rows, "ours-safest")
    assert c["verdict"] == REPRODUCED
    greedy = next(x for x in c["comparisons"] if x["cell"] == "large" and "Greedy" in x["comparison"])
    assert greedy["dropped_seeds"] == [45] and greedy["n"] == len(SEEDS) - 1


def test_a_claim_about_medium_and_large_names_the_scale_it_lacks() -> None:
    rows = [r for r in good() if r["scenario"] == "medium"]
    c = claim(rows, "no-repair-abandons")
    assert c["missing"] == ["large"] and c["verdict"] == REPRODUCED
    assert any("Large missing" in line for line in claims_markdown(rows))
    rows = [row("factory", "ours"), row("factory", "greedy", safe_completion=0.5)]
    got = verdicts(rows)
    assert got.pop("ours-clean") == REPRODUCED
    assert set(got.values()) == {NOT_IN_GRID}, got


def test_the_bootstrap_is_reproducible_and_too_few_seeds_decide_nothing() -> None:
    d = [0.1, 0.2, -0.05, 0.3, 0.15, 0.12]
    assert interval(d) == interval(d)
    mu, lo, hi = interval(d)
    assert lo < mu < hi and math.isclose(mu, sum(d) / len(d)) and BOOT_N >= 1000
    few = [row("medium", "ours", s, safe_completion=1.0) for s in range(MIN_PAIRS - 1)]
    other = [row("medium", "greedy", s, safe_completion=0.0) for s in range(MIN_PAIRS - 1)]
    c = compare("medium", "x", few, other, lambda r: float(r["safe_completion"]), None)
    assert c.verdict == NOT_DISTINGUISHABLE and c.lo == c.hi == 1.0


def test_the_markdown_tallies_the_three_verdicts_and_a_cell_is_judged_by_its_scenario() -> None:
    md = claims_markdown(good())
    assert md[2].startswith("9 reproduced, 0 not distinguishable, 0 contradicted, 0 not in this grid")
    assert any(line.startswith("  - medium: Ours − Greedy, safe_completion: mean +0.250, 95% [") for line in md)
    assert [base(s) for s in ("medium", "medium:sensed", "factory@0.5", "large@0.25:sensed")] == [
        "medium", "medium", "factory", "large"]
