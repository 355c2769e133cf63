"""The results page (`forestboard bench --results FILE`): the grid's tables and plots, the command and the machine,
and the measured numbers printed beside the paper's (forestboard.evaluation.paper_numbers), cell by cell, after the paper's
claims decided one by one over the grid by paired statistics (forestboard.evaluation.claims: reproduced, not
distinguishable, contradicted, not in this grid), and the baselines under each gate setting
(forestboard.evaluation.gate_table).

The page is regenerated as a whole except for the text between the NOTES markers, which is written by a person
after reading the numbers and is carried over from the existing FILE."""

from __future__ import annotations

import os
import platform
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from forestboard.evaluation import paper_numbers as paper
from forestboard.evaluation.claims import claims_markdown
from forestboard.evaluation.gate_table import gate_table
from forestboard.evaluation.aggregate import cells, mean, std, values
from forestboard.evaluation.grid import display, row_cell
from forestboard.evaluation.noisy_table import noisy_table
from forestboard.evaluation.tables import NOTES, median_iqr, pm, tables

NOTES_BEGIN = "<!-- notes:begin (hand-written; kept when the page is regenerated) -->"
NOTES_END = "<!-- notes:end -->"
DIGITS = {"raw_completion": 3, "safe_completion": 3, "decision_time_s": 2, "t_verify": 2, "cand_per_epoch": 2}
HEADERS = {
    "raw_completion": "Raw compl.", "safe_completion": "Safe compl.", "invalid": "Invalid",
    "lock_violations": "Lock", "duplicates": "Dup.", "abandoned": "Aband.", "disruption_events": "Disr. ev.",
    "viol_per_100": "Viol./100", "recovery_epochs": "Recovery", "decision_time_s": "Decision (s)",
    "executable_nodes": "Task nodes", "epochs": "Decision epochs", "candidate_evals": "Cand. evals",
    "cand_per_epoch": "Cand./epoch", "t_verify": "Verify (s)",
}


def machine() -> list[str]:
    """Cores, CPU model, Python and platform (no file-system paths)."""
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return [f"- cores: {os.cpu_count()}" + (f" ({model})" if model else ""),
            f"- Python {platform.python_version()} ({platform.python_implementation()})",
            f"- platform: {platform.platform()}"]


def _ref(pair: paper.Pair, col: str) -> str:
    if pair is None:
        return "—"
    d = DIGITS.get(col, 1)
    return f"{pair[0]:.{d}f} ± {pair[1]:.{d}f}"


def _side_by_side(title: str, cols: Sequence[str], keyed: list[tuple[str, list[dict[str, Any]], dict[str, paper.Pair]]]
                  ) -> list[str]:
    lines = [f"### {title}", "", "| Row | Seeds | " + " | ".join(HEADERS[c] for c in cols) + " |",
             "|---|--:|" + "--:|" * len(cols)]
    for label, rows, ref in keyed:
        out = [f"{pm(values(rows, c), DIGITS.get(c, 1))}<br>paper {_ref(ref.get(c), c)}" for c in cols]
        lines.append(f"| {label} | {len(rows)} | " + " | ".join(out) + " |")
    return lines


def comparison(rows: list[dict[str, Any]]) -> list[str]:
    grid = cells(rows)
    parts: list[str] = [*claims_markdown(rows), "",
                        "Each cell below: measured mean ± std, then the paper's value (a paper dash — is an all-zero "
                        "channel). What is reproduced is decided by the claims above, not cell by cell; times are "
                        "another implementation on another machine.", ""]
    blocks = []
    fac = grid.get("factory", {})
    keyed = [(display(m), fac[m], paper.TABLE3[m]) for m in fac if m in paper.TABLE3]
    if keyed:
        blocks.append(("Table 3 — factory", paper.TABLE3_COLUMNS, keyed))
    keyed = [(f"{display(s)} {display(m)}", grid[s][m], paper.TABLE4[(s, m)])
             for s in ("medium", "large") for m in grid.get(s, {}) if (s, m) in paper.TABLE4]
    if keyed:
        blocks.append(("Table 4 — Medium/Large", paper.TABLE4_COLUMNS, keyed))
    med = grid.get("medium", {})
    keyed = [(display(m), med[m], paper.TABLE5[m]) for m in med if m in paper.TABLE5]
    if keyed:
        blocks.append(("Table 5 — Medium ablation", paper.TABLE5_COLUMNS, keyed))
    for title, cols, keyed in blocks:
        parts += [*_side_by_side(title, cols, keyed), ""]
    rt = [s for s in ("small", "medium", "large", "xl") if "ours" in grid.get(s, {})]
    if rt:
        parts += ["### Table 6 — runtime (ours)", "",
                  "| Scenario | Seeds | Task nodes | Decision epochs | Cand. evals | Cand./epoch | Verify (s) | Total (s) "
                  "| Proposal (s) |", "|---|--:|--:|--:|--:|--:|--:|--:|--:|"]
        for s in rt:
            rs, ref = grid[s]["ours"], paper.TABLE6[s]
            cpe = [r["candidate_evals"] / r["epochs"] for r in rs if r.get("epochs")]

            def p(t: tuple[float, ...], d: int = 1) -> str:
                return " ± ".join(f"{x:.{d}f}" for x in t)

            def q(t: tuple[float, ...]) -> str:
                return f"{t[0]:.1f} [{t[1]:.1f},{t[2]:.1f}]" if len(t) == 3 else f"{t[0]:.1f}"

            parts.append(
                f"| {display(s)} | {len(rs)} (paper {int(ref['seeds'][0])}) "
                f"| {pm(values(rs, 'executable_nodes'), 1)}<br>paper {p(ref['executable_nodes'])} "
                f"| {median_iqr(values(rs, 'epochs'))}<br>paper {q(ref['epochs'])} "
                f"| {median_iqr(values(rs, 'candidate_evals'))}<br>paper {q(ref['candidate_evals'])} "
                f"| {pm(cpe, 2)}<br>paper {p(ref['cand_per_epoch'], 2)} "
                f"| {pm(values(rs, 't_verify'), 2)}<br>paper {p(ref['t_verify'], 2)} "
                f"| {pm(values(rs, 'decision_time_s'), 2)}<br>paper {p(ref['decision_time_s'], 2)} "
                f"| {pm(values(rs, 'proposal_time_s'), 2)}<br>paper — |")
        parts.append("")
    return parts


def _kept_notes(path: Path) -> list[str]:
    if not path.exists():
        return [NOTES_BEGIN, "", "(to be written after reading the numbers above)", "", NOTES_END]
    text = path.read_text()
    if NOTES_BEGIN in text and NOTES_END in text:
        inner = text.split(NOTES_BEGIN, 1)[1].split(NOTES_END, 1)[0]
        return [NOTES_BEGIN + inner + NOTES_END]
    return [NOTES_BEGIN, "", "(to be written after reading the numbers above)", "", NOTES_END]


def _not_run(jobs: Sequence[Any]) -> list[str]:
    if not jobs:
        return []
    per: dict[tuple[str, str], list[int]] = {}
    for j in jobs:
        per.setdefault((j.cell, j.method), []).append(j.seed)
    lines = [f"- **not run**: {len(jobs)} job(s) of the grid were not done when this page was written:"]
    for (s, m), seeds in per.items():
        lines.append(f"  - {display(s)} {display(m)}: {len(seeds)} seed(s) ({min(seeds)}-{max(seeds)})")
    return lines


def _grid_facts(rows: list[dict[str, Any]], workers: int, wall_s: float) -> list[str]:
    ok = [r for r in rows if r.get("status") == "ok"]
    failed = [r for r in rows if r.get("status") != "ok"]
    by_scn: dict[str, list[float]] = {}
    for r in ok:
        by_scn.setdefault(r["scenario"], []).append(float(r.get("wall_s", 0.0)))
    where = f"{workers} worker process(es)" if workers else "an external Dask cluster"
    lines = [f"- {len(rows)} runs ({len(ok)} ok, {len(failed)} failed), {where}; this "
             f"invocation took {wall_s / 60:.1f} min (a resumed invocation counts only the jobs it ran)"]
    for s, xs in by_scn.items():
        lines.append(f"- {display(s)}: {len(xs)} runs, {sum(xs) / 60:.1f} min of job wall-clock "
                     f"({mean(xs) or 0:.1f} ± {std(xs) or 0:.1f} s per run, peers and physics included)")
    for r in failed[:10]:
        lines.append(f"- failed: {row_cell(r)} seed {r['seed']} {r['method']}: {r.get('error', '')}")
    return lines


def write_results_page(path: Path, rows: list[dict[str, Any]], pngs: Sequence[Path], *, command: str,
                       workers: int, wall_s: float, not_run: Sequence[Any] = ()) -> None:
    """Write the results page to `path`, copying the plots to img/results/ beside it."""
    img = path.parent / "img" / "results"
    img.mkdir(parents=True, exist_ok=True)
    links = []
    for p in pngs:
        shutil.copyfile(p, img / p.name)
        links.append(f"![{p.stem.replace('_', ' ')}](img/results/{p.name})")
    notes = _kept_notes(path)
    parts = [
        "# Results: the paper's evaluation, re-run", "",
        "This page is generated by `forestboard bench` (the tables, plots, machine and side-by-side numbers) "
        "except for the section *Reading the comparison*, which is written by hand from these numbers.", "",
        "## Command", "", "```", command, "```", "",
        "## Machine", "", *machine(), "",
        "## Grid", "", *_grid_facts(rows, workers, wall_s), *_not_run(not_run), "",
        "## Tables", "", NOTES, "",
    ]
    for lines in tables(rows).values():
        parts += [*lines, ""]
    parts += ["## Plots", ""]
    for link in links:
        parts += [link, ""]
    stops = noisy_table(cells(rows)) or ["The grid ran no noisy method.", ""]
    parts += ["## What the verifier stops (noisy agent)", "", *stops]
    gates = gate_table(rows) or ["The grid ran no baseline under another gate setting (`bench --gate "
                                 "interval,instant,none`)."]
    parts += ["## Against the paper", "", *comparison(rows),
              "## How coarse is the coarse gate", "",
              "The baselines under each setting of their gate: `interval` (the registered baselines: declared "
              "windows and locks judged over the proposal's whole predicted interval), `instant` (judged at the "
              "proposal's tick only), `none` (the allocator's output committed unchecked), beside ours. *Share of "
              "it* is ours' margin under that setting over the paper's margin (Table 4, ours' mean safe completion "
              "minus the baseline's).", "", *gates, "",
              "## Reading the comparison", "", *notes, ""]
    path.write_text("\n".join(parts))
