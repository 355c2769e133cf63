"""The noisy agent's per-kind table in `forestboard bench`: each noisy row carries the counts read from its own
ledger, and the results page sums them per scenario beside both noisy methods' audited numbers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main
from forestboard.evaluation.noisy_kinds import KINDS, kind_of
from forestboard.evaluation.noisy_table import noisy_table

pytestmark = pytest.mark.timeout(300)


def test_kind_of_reads_only_the_noisy_agents_ids() -> None:
    assert kind_of("noisy-e3-1-dep-n04-r02") == "dep"
    assert kind_of("noisy-e3-0-ok-n04-r02") == "ok"
    assert kind_of("r01-e3-dep-1") is None
    assert kind_of("noisy-e3-1-bogus") is None


def test_a_noisy_grid_row_carries_its_kinds_and_the_page_prints_them(tmp_path: Path) -> None:
    out, page = tmp_path / "out", tmp_path / "docs" / "results.md"
    page.parent.mkdir()
    assert main(["bench", "--scenarios", "factory", "--methods", "noisy-agent,noisy-agent-unverified", "--seeds",
                 "42", "--jobs", "2", "--out", str(out), "--results", str(page), "--quiet"]) == 0
    rows = {json.loads(p.read_text())["method"]: json.loads(p.read_text()) for p in (out / "rows").glob("*.json")}
    verified, unverified = rows["noisy-agent"]["noisy_kinds"], rows["noisy-agent-unverified"]["noisy_kinds"]
    assert set(verified) == set(KINDS)
    wrong = [k for k in KINDS if k != "ok"]
    assert sum(verified[k]["proposed"] for k in wrong) > 0
    assert all(verified[k]["committed"] == 0 for k in wrong), verified
    assert all(verified[k]["rejected"] <= verified[k]["refused"] <= verified[k]["proposed"] for k in KINDS)
    assert sum(unverified[k]["committed"] for k in wrong) > 0, unverified
    assert all(unverified[k]["refused"] == 0 for k in KINDS), unverified
    text = page.read_text()
    assert "### What the verifier stops — Factory (1 / 1 seeds)" in text
    assert "| noisy-agent-unverified | 1 |" in text


def test_the_table_is_empty_without_noisy_rows() -> None:
    assert noisy_table({"factory": {"ours": [{"invalid": 0}]}}) == []
