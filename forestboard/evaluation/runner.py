"""Running a grid of missions (forestboard.evaluation.grid) on a Dask cluster (forestboard.evaluation.cluster:
an embedded LocalCluster of `--jobs` workers, or an external one by its scheduler address), and writing what it
produced into one output folder.

The grid resumes: a job whose ledger and ok row are already in the folder is skipped. Every job ends as a row: a
job that raises is retried a bounded number of times and then is a failed row with its one-line error, a job past
the per-job timeout is a failed row, a job whose worker died is rescheduled on another worker. Ctrl-C or SIGTERM
ends the grid at once (an embedded cluster is closed with its workers), and the next invocation re-runs what was
left. Progress, one line per finished job with the elapsed time and an estimate of what remains, goes to stderr,
after a line with the scheduler's address and its dashboard's."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from forestboard.errors import UserError
from forestboard.evaluation import aggregate, grid
from forestboard.evaluation.cluster import DEFAULT_RETRIES, run_on_cluster
from forestboard.evaluation.tables import tables_markdown


def prepare_out(out: Path) -> None:
    """Make the output folder and its ledgers/ and rows/ (UserError when it is not writable)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "ledgers").mkdir(exist_ok=True)
        (out / "rows").mkdir(exist_ok=True)
        probe = out / ".bench-write-probe"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UserError(f"--out {out}: not writable ({err.strerror or err})") from None


def fmt_s(s: float) -> str:
    """Seconds as m:ss, or h:mm:ss from an hour on."""
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _row_brief(r: dict[str, Any]) -> str:
    """One job's row in one progress line."""
    head = f"{grid.row_cell(r)} s{r['seed']} {r['method']}"
    if r.get("status") != "ok":
        return f"{head}: FAILED {r.get('error', '')}"
    dt, pt = r.get("decision_time_s") or 0.0, r.get("proposal_time_s") or 0.0
    return (f"{head}: raw {r.get('raw_completion', 0):.3f} safe {r.get('safe_completion', 0):.3f} "
            f"inv {r.get('invalid', 0)} lock {r.get('lock_violations', 0)} dup {r.get('duplicates', 0)} "
            f"decide {dt:.2f}s propose {pt:.2f}s wall {r.get('wall_s', 0):.1f}s")


def run_grid(jobs: list[grid.Job], out: Path, workers: int, quiet: bool = False, *, scheduler: str | None = None,
             retries: int = DEFAULT_RETRIES, timeout: float | None = None) -> list[dict[str, Any]]:
    """Run the jobs not already done in `out` (on the cluster at `scheduler`, or an embedded one of `workers`
    workers); return one row per job, in grid order."""
    rows: dict[grid.Job, dict[str, Any]] = {}
    todo: list[grid.Job] = []
    for j in jobs:
        done = grid.load_done_row(out, j)
        if done is not None:
            rows[j] = done
        else:
            todo.append(j)
    total, before = len(jobs), len(rows)
    if rows:
        print(f"bench: {len(rows)} of {total} jobs already done in {out}, skipping them (resume)", file=sys.stderr)
    if not todo:
        return [rows[j] for j in jobs]
    t0 = time.monotonic()

    def report(row: dict[str, Any], finished: int) -> None:
        if not quiet:
            el = time.monotonic() - t0
            eta = el / finished * (len(todo) - finished)
            print(f"[{before + finished:4d}/{total}] {fmt_s(el)} elapsed, ETA {fmt_s(eta)}  {_row_brief(row)}",
                  file=sys.stderr, flush=True)

    rows.update(run_on_cluster(todo, out, scheduler, workers, retries=retries, timeout=timeout, report=report))
    if not quiet:
        where = f"on {scheduler}" if scheduler else f"with {workers} worker(s)"
        print(f"bench: ran {len(todo)} job(s) in {fmt_s(time.monotonic() - t0)} {where}", file=sys.stderr)
    return [rows[j] for j in jobs]


def done_rows(jobs: list[grid.Job], out: Path) -> tuple[list[dict[str, Any]], list[grid.Job]]:
    """The rows of the jobs already done in `out`, and the jobs that are not (`--no-run`)."""
    done = {j: grid.load_done_row(out, j) for j in jobs}
    return [r for r in done.values() if r is not None], [j for j, r in done.items() if r is None]


def write_outputs(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Write runs.csv, runs.json, tables.md and the plots into `out`; the plots' paths."""
    from forestboard.evaluation import plots  # matplotlib, loaded once the grid has run

    aggregate.write_csv(out / "runs.csv", rows)
    aggregate.write_json(out / "runs.json", rows)
    (out / "tables.md").write_text(tables_markdown(rows))
    return plots.write_plots(rows, out)
