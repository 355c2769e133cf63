"""`forestboard bench --robots N`: a warehouse grid runs at N robots, its rows and ledgers say so."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main


@pytest.mark.timeout(240)
def test_a_warehouse_grid_runs_at_the_asked_fleet_size(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["bench", "--scenarios", "warehouse", "--robots", "10", "--methods", "ours", "--seeds", "42",
                 "--jobs", "1", "--out", str(out), "--quiet"]) == 0
    rows = json.loads((out / "runs.json").read_text())
    rows = rows if isinstance(rows, list) else rows["rows"]
    (row,) = rows
    assert (row["scenario"], row["robots"], row["status"]) == ("warehouse", 10, "ok")
    ledgers = [p.name for p in (out / "ledgers").rglob("*.mcap")]
    assert ledgers and all("-n10" in name for name in ledgers)
