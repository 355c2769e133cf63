"""Running a grid of missions (forestboard.evaluation.grid) in parallel worker processes, and writing what it
produced into one output folder.

Each job runs in a spawned worker (fresh interpreter, the process-wide GC settings of forestboard.runtime).
The grid resumes: a job whose row is already in the folder is skipped. A worker that dies takes its pool with
it; the jobs it left unfinished run again in a new pool, and a job whose worker died twice becomes a failed
row. A job that raises is a failed row with its one-line error. Ctrl-C or SIGTERM ends the grid at once, the
workers terminated, and the next invocation re-runs what they were running. Progress, one line per finished
job with the elapsed time and an estimate of what remains, goes to stderr."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from forestboard.errors import UserError
from forestboard.evaluation import grid
from forestboard.evaluation.tables import tables_markdown
from forestboard.runtime import tune_gc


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


def _fmt_s(s: float) -> str:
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


def run_grid(jobs: list[grid.Job], out: Path, workers: int, quiet: bool = False) -> list[dict[str, Any]]:
    """Run the jobs not already done in `out`; return one row per job, in grid order."""
    rows: dict[grid.Job, dict[str, Any]] = {}
    todo: list[grid.Job] = []
    for j in jobs:
        done = grid.load_done_row(out, j)
        if done is not None:
            rows[j] = done
        else:
            todo.append(j)
    total = len(jobs)
    if rows:
        print(f"bench: {len(rows)} of {total} jobs already done in {out}, skipping them (resume)", file=sys.stderr)
    t0 = time.monotonic()
    finished = 0
    attempts: dict[grid.Job, int] = {}
    ctx = multiprocessing.get_context("spawn")
    pending = list(todo)
    while pending:
        with cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(pending))), mp_context=ctx,
                                    initializer=tune_gc) as pool, _workers_end_with(pool):
            futures = {pool.submit(grid.run_job, j, str(out)): j for j in pending}
            pending = []
            broken = False
            for fut in cf.as_completed(futures):
                j = futures[fut]
                try:
                    row = fut.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    attempts[j] = attempts.get(j, 0) + 1
                    if attempts[j] >= 2:
                        row = {**j.row(), "status": "failed", "error": "worker process died while running this job"}
                        grid.write_row(out, j, row)
                    else:
                        pending.append(j)
                        continue
                except Exception as err:  # noqa: BLE001
                    row = {**j.row(), "status": "failed",
                           "error": f"{type(err).__name__}: {' '.join(str(err).split())}"[:300]}
                    grid.write_row(out, j, row)
                rows[j] = row
                finished += 1
                if not quiet:
                    el = time.monotonic() - t0
                    eta = el / finished * (len(todo) - finished)
                    print(f"[{len(rows):4d}/{total}] {_fmt_s(el)} elapsed, ETA {_fmt_s(eta)}  {_row_brief(row)}",
                          file=sys.stderr, flush=True)
            if broken and not quiet:
                print(f"bench: a worker process died; re-running {len(pending)} unfinished job(s)", file=sys.stderr)
    if todo and not quiet:
        print(f"bench: ran {len(todo)} job(s) in {_fmt_s(time.monotonic() - t0)} with {workers} worker(s)",
              file=sys.stderr)
    return [rows[j] for j in jobs]


@contextlib.contextmanager
def _workers_end_with(pool: cf.ProcessPoolExecutor) -> Iterator[None]:
    """Ctrl-C or SIGTERM ends the grid at once: the workers are terminated (not left running jobs nobody will
    collect), and the jobs they were running are re-run by the next invocation (their partial ledgers are
    cleared)."""
    previous = signal.getsignal(signal.SIGTERM)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    except KeyboardInterrupt:
        for proc in list(getattr(pool, "_processes", {}).values()):  # the executor has no public way to kill
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, previous)


def _interrupt(_signum: int, _frame: object) -> None:
    """SIGTERM handled as Ctrl-C."""
    raise KeyboardInterrupt


def done_rows(jobs: list[grid.Job], out: Path) -> tuple[list[dict[str, Any]], list[grid.Job]]:
    """The rows of the jobs already done in `out`, and the jobs that are not (`--no-run`)."""
    done = {j: grid.load_done_row(out, j) for j in jobs}
    return [r for r in done.values() if r is not None], [j for j, r in done.items() if r is None]


def write_outputs(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Write runs.csv, runs.json, tables.md and the plots into `out`; the plots' paths."""
    from forestboard.evaluation import plots  # matplotlib, loaded once the grid has run

    grid.write_csv(out / "runs.csv", rows)
    grid.write_json(out / "runs.json", rows)
    (out / "tables.md").write_text(tables_markdown(rows))
    return plots.write_plots(rows, out)
