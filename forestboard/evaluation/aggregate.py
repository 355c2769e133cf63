"""Aggregating a grid's rows: the runs.csv / runs.json columns, rows grouped by cell and method, and the mean and
standard deviation of a metric over a group (what the tables, plots and results page read)."""

from __future__ import annotations

import csv
import json
import math
import statistics
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from forestboard.evaluation.grid import method_sort_key, row_cell, scenario_sort_key

BASE_COLUMNS: tuple[str, ...] = ("scenario", "seed", "method", "status", "error")  # then stress, hazards if any
SUMMARY_KEYS: tuple[str, ...] = (
    "raw_completion", "safe_completion", "invalid", "invalid_knowable", "invalid_unforeseeable", "lock_violations", "duplicates", "abandoned",
    "disruption_events", "viol_per_100", "recovery_epochs", "executable_nodes", "epochs", "candidate_evals",
    "decision_time_s", "proposal_time_s", "t_verify", "t_ect", "t_repair", "t_decide", "t_propose", "wall_s",
)


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    cols = list(BASE_COLUMNS)
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    tail = [c for c in ("head_hash", "state_digest", "wall_s") if c in cols]
    return [c for c in cols if c not in tail] + tail


def cells(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """ok rows grouped cell -> method (both in the paper's order; a cell is `row_cell`)."""
    grouped: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in rows:
        if r.get("status") == "ok":
            grouped.setdefault(row_cell(r), {}).setdefault(r["method"], []).append(r)
    return {s: {m: grouped[s][m] for m in sorted(grouped[s], key=method_sort_key)}
            for s in sorted(grouped, key=scenario_sort_key)}


def values(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return out


def mean(xs: Sequence[float]) -> float | None:
    return statistics.fmean(xs) if xs else None


def std(xs: Sequence[float]) -> float | None:
    """Sample standard deviation (0 for one value), as in the paper's mean ± std."""
    if not xs:
        return None
    return statistics.stdev(xs) if len(xs) > 1 else 0.0


def summary(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """cell -> method -> {n, failed, <metric>: mean} for the `--json` output."""
    failed: dict[tuple[str, str], int] = {}
    for r in rows:
        if r.get("status") != "ok":
            failed[(row_cell(r), r["method"])] = failed.get((row_cell(r), r["method"]), 0) + 1
    out: dict[str, dict[str, dict[str, Any]]] = {}
    grouped = cells(rows)
    keys = {(row_cell(r), r["method"]) for r in rows}
    for s, m in sorted(keys, key=lambda k: (scenario_sort_key(k[0]), method_sort_key(k[1]))):
        ok = grouped.get(s, {}).get(m, [])
        entry: dict[str, Any] = {"n": len(ok), "failed": failed.get((s, m), 0)}
        for k in SUMMARY_KEYS:
            mu = mean(values(ok, k))
            entry[k] = None if mu is None else round(mu, 6)
        out.setdefault(s, {})[m] = entry
    return out


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    cols = columns(rows)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else ("" if v is None else v)
                        for k, v in r.items()})


def write_json(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    path.write_text(json.dumps(rows, indent=1, sort_keys=False) + "\n")
