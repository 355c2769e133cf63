"""The paper's Tables 3-6 as Markdown, built from bench rows: each table appears only for the cells the grid holds,
in the paper's layout (mean ± std; median [IQR] for decision epochs and candidate evaluations in Table 6). Beside
the paper's time column (decision time) each table has a proposal-time column, so the methods are compared like
for like (see NOTES). Table 3 holds every factory cell (a Cell column appears once there is more than the plain
"factory": stress levels, sensed mode), Table 4 every Medium and Large cell (both hazard modes, any stress);
Tables 5 and 6 keep to the plain cells (stress 0, declared hazards), as the paper's do."""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from typing import Any

from forestboard.evaluation.aggregate import cells, mean, std, values
from forestboard.evaluation.grid import ABLATION_SET, PAPER_BASELINES, SCALE_ORDER, display, row_cell, split_cell

Rows = list[dict[str, Any]]


def pm(xs: Sequence[float], digits: int) -> str:
    """'mean ± std' with `digits` decimals, or an em dash when there are no values."""
    mu, sd = mean(xs), std(xs)
    if mu is None or sd is None:
        return "—"
    return f"{mu:.{digits}f} ± {sd:.{digits}f}"


def median_iqr(xs: Sequence[float], digits: int = 1) -> str:
    if not xs:
        return "—"
    if len(xs) == 1:
        return f"{xs[0]:.{digits}f}"
    q1, med, q3 = statistics.quantiles(xs, n=4, method="inclusive")
    return f"{med:.{digits}f} [{q1:.{digits}f},{q3:.{digits}f}]"


def _md(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" if i < 2 else "--:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return lines


def _ratio(rows: Rows, num: str, den: str) -> list[float]:
    return [float(r[num]) / float(r[den]) for r in rows
            if isinstance(r.get(num), (int, float)) and isinstance(r.get(den), (int, float)) and r[den]]


Column = tuple[str, Callable[[Rows], str]]


def _col(key: str, digits: int) -> Callable[[Rows], str]:
    return lambda rs: pm(values(rs, key), digits)


FACTORY_COLUMNS: list[Column] = [
    ("Seeds", lambda rs: str(len(rs))),
    ("Safe compl.", _col("safe_completion", 3)), ("Invalid", _col("invalid", 1)),
    ("Lock viol.", _col("lock_violations", 1)), ("Dup.", _col("duplicates", 1)),
    ("Viol./100", _col("viol_per_100", 1)), ("Disr. ev.", _col("disruption_events", 1)),
    ("Decision (s)", _col("decision_time_s", 2)), ("Proposal (s)", _col("proposal_time_s", 2)),
]
MAIN_COLUMNS: list[Column] = [
    ("Seeds", lambda rs: str(len(rs))),
    ("Raw compl.", _col("raw_completion", 3)), ("Safe compl.", _col("safe_completion", 3)),
    ("Invalid", _col("invalid", 1)), ("Lock", _col("lock_violations", 1)), ("Dup.", _col("duplicates", 1)),
    ("Aband.", _col("abandoned", 1)), ("Disr. ev.", _col("disruption_events", 1)),
    ("Decision (s)", _col("decision_time_s", 2)), ("Proposal (s)", _col("proposal_time_s", 2)),
]
ABLATION_COLUMNS: list[Column] = [
    ("Seeds", lambda rs: str(len(rs))),
    ("Safe compl.", _col("safe_completion", 3)), ("Invalid", _col("invalid", 1)),
    ("Abandoned", _col("abandoned", 1)), ("Disr. ev.", _col("disruption_events", 1)),
    ("Recovery", _col("recovery_epochs", 1)),
]
RUNTIME_COLUMNS: list[Column] = [
    ("Seeds", lambda rs: str(len(rs))),
    ("Task nodes", _col("executable_nodes", 1)),
    ("Decision epochs", lambda rs: median_iqr(values(rs, "epochs"))),
    ("Cand. evals", lambda rs: median_iqr(values(rs, "candidate_evals"))),
    ("Cand./epoch", lambda rs: pm(_ratio(rs, "candidate_evals", "epochs"), 2)),
    ("Verify (s)", _col("t_verify", 2)), ("Total (s)", _col("decision_time_s", 2)),
    ("Proposal (s)", _col("proposal_time_s", 2)),
]


def _failed_note(rows: Rows, keys: set[tuple[str, str]]) -> list[str]:
    bad = [r for r in rows if r.get("status") != "ok" and (row_cell(r), r["method"]) in keys]
    if not bad:
        return []
    lines = ["", f"{len(bad)} run(s) of these cells failed and are left out of the means:"]
    lines += [f"- {row_cell(r)} seed {r['seed']} {r['method']}: {r.get('error', '')}" for r in bad[:20]]
    if len(bad) > 20:
        lines.append(f"- ... and {len(bad) - 20} more (see runs.csv)")
    return lines


def in_table4(method: str) -> bool:
    """Table 4 holds the baselines and internal variants; the ablation-only variants go to Table 5."""
    return method in PAPER_BASELINES or method not in ABLATION_SET


def tables(rows: Rows) -> dict[str, list[str]]:
    """Table name -> its Markdown lines (only the tables whose cells the rows hold)."""
    grid = cells(rows)
    out: dict[str, list[str]] = {}
    factory = [c for c in grid if split_cell(c)[0] == "factory"]
    if factory:
        lead = ["Cell"] if factory != ["factory"] else []
        body = [[*([display(c)] if lead else []), display(m), *(f(rs) for _, f in FACTORY_COLUMNS)]
                for c in factory for m, rs in grid[c].items()]
        out["table3"] = ["### Table 3 — factory validation", "",
                         *_md([*lead, "Method", *(h for h, _ in FACTORY_COLUMNS)], body),
                         *_failed_note(rows, {(c, m) for c in factory for m in grid[c]})]
    main = [c for c in grid if split_cell(c)[0] in ("medium", "large")]
    if main:
        body = [[display(s), display(m), *(f(rs) for _, f in MAIN_COLUMNS)]
                for s in main for m, rs in grid[s].items() if in_table4(m)]
        out["table4"] = ["### Table 4 — Medium/Large audited comparison", "",
                         *_md(["Scenario", "Method", *(h for h, _ in MAIN_COLUMNS)], body),
                         *_failed_note(rows, {(s, m) for s in main for m in grid[s]})]
    abl = [m for m in grid.get("medium", {}) if m in ABLATION_SET]
    if len(abl) > 1:
        body = [[display(m), *(f(grid["medium"][m]) for _, f in ABLATION_COLUMNS)] for m in abl]
        out["table5"] = ["### Table 5 — Medium ablation", "",
                         *_md(["Method", *(h for h, _ in ABLATION_COLUMNS)], body)]
    scales = [s for s in SCALE_ORDER if "ours" in grid.get(s, {})]
    if scales:
        body = [[display(s), *(f(grid[s]["ours"]) for _, f in RUNTIME_COLUMNS)] for s in scales]
        out["table6"] = ["### Table 6 — runtime instrumentation (ours)", "",
                         *_md(["Scenario", *(h for h, _ in RUNTIME_COLUMNS)], body)]
    return out


NOTES = (
    "Values are mean ± sample standard deviation over the seeds of each cell (Table 6: median [IQR] for decision "
    "epochs and candidate evaluations). Counts are raw event counts from the independent auditor. Decision (s) "
    "(Table 6: Total) is the governor's decision wall-clock, physics and proposal generation excluded; Proposal (s) "
    "is the time spent generating proposals, for every method: the robots' bid planning (CPU time of each robot's "
    "thread, summed over the robots and the mission) and the in-process sources (allocators, the noisy agent, the "
    "repairer or global replanner; governor wall-clock) for ours and its ablations, the allocator alone for a "
    "baseline, whose robots' bids are dropped. Recovery is the mean number of decision epochs from a disturbance to "
    "the next verified commitment on the affected branch (— when no run of the cell had a disturbance). Unlike "
    "the paper, all-zero channels are printed as 0.0 ± 0.0 rather than a dash."
)


def tables_markdown(rows: Rows, title: str = "# forestboard bench — tables") -> str:
    parts = [title, "", NOTES, ""]
    for lines in tables(rows).values():
        parts += [*lines, ""]
    if len(parts) == 4:
        parts += ["(no cell of the grid matches a paper table)", ""]
    return "\n".join(parts)
