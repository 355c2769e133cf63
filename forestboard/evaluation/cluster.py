"""The grid on Dask distributed: one code path for the embedded `LocalCluster` (`bench --jobs N`, the default) and
an external cluster (`bench --scheduler tcp://host:8786` or `--scheduler FILE`, a scheduler file).

Theory of operation. Each job not yet done in the output folder is one Dask task, keyed by the output folder and
the job's key (cell, method, seed), so submitting the same grid twice to one scheduler runs each job once. The task
runs the job in a job host on the worker (forestboard.evaluation.jobhost) and returns its row and files; this
client writes them into the output folder as each task finishes, the ledger first and the row last (atomically),
so "ledger + ok row" still means done and a rerun skips it (resume).

Failures, each ending as a failed row in the tables, never a dropped job:
- a job that fails (its mission raised) is retried `retries` times (default 2) and then recorded with its error;
- a job that runs past `timeout` seconds is killed and recorded as timed out (not retried);
- a worker that dies mid-job has its job rescheduled by the scheduler on another worker; a job that has taken
  `distributed.scheduler.allowed-failures` + 1 workers down (default 4) is recorded as failed (KilledWorker).
Ctrl-C or SIGTERM cancels what is left; an embedded cluster is closed with its workers and their job hosts."""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from forestboard.errors import UserError
from forestboard.evaluation import grid
from forestboard.evaluation.jobhost import dask_task

DEFAULT_RETRIES = 2
CONNECT_TIMEOUT_S = 15.0


@contextlib.contextmanager
def client_for(scheduler: str | None, workers: int) -> Iterator[Any]:
    """A Dask client: of the scheduler at `scheduler` (an address with '://', or a scheduler file), or of an
    embedded LocalCluster of `workers` single-threaded worker processes on loopback."""
    from distributed import Client, LocalCluster

    if scheduler is None:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client
        return
    kwargs: dict[str, Any]
    if "://" in scheduler:
        kwargs = {"address": scheduler}
    elif Path(scheduler).is_file():
        kwargs = {"scheduler_file": scheduler}
    else:
        raise UserError(f"--scheduler {scheduler}: neither an address like tcp://host:8786 nor a scheduler file")
    try:
        client = Client(timeout=CONNECT_TIMEOUT_S, **kwargs)
    except (OSError, TimeoutError, ValueError) as err:
        raise UserError(f"--scheduler {scheduler}: no scheduler answered ({' '.join(str(err).split())[:160]})") \
            from None
    with client:
        yield client


def task_key(out: Path, job: grid.Job) -> str:
    """The Dask key of `job` writing into `out`: the same grid into the same folder is the same task."""
    folder = hashlib.sha256(str(out.resolve()).encode()).hexdigest()[:12]
    return f"bench-{folder}-{job.key}"


def store(out: Path, job: grid.Job, result: dict[str, Any]) -> dict[str, Any]:
    """Write a finished task's files into `out`, the row last; the row."""
    grid.clear_job(out, job)
    for rel, data in result.get("files", {}).items():
        path = out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    row: dict[str, Any] = result["row"]
    row.pop("timed_out", None)
    grid.write_row(out, job, row)
    return row


def failed_row(out: Path, job: grid.Job, error: str, attempts: int | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {**job.row(), "status": "failed", "error": error[:300]}
    if attempts is not None:
        row["attempts"] = attempts
    grid.clear_job(out, job)
    grid.write_row(out, job, row)
    return row


def attempts(client: Any, key: str) -> int:
    """How many times the scheduler sent task `key` to a worker (its own transition record)."""
    return sum(1 for t in client.story(key) if t[0] == "scheduler" and t[2:4] == ("waiting", "processing"))


def _error_of(err: BaseException, n: int) -> str:
    from distributed import KilledWorker

    if isinstance(err, KilledWorker):
        return f"the worker running this job died each time it was scheduled ({n} times, KilledWorker)"
    msg = " ".join(str(err).split()) or type(err).__name__
    return f"{msg} (failed {n} times)" if type(err).__name__ == "JobFailed" else f"{type(err).__name__}: {msg}"


def run_on_cluster(todo: list[grid.Job], out: Path, scheduler: str | None, workers: int, *, retries: int,
                   timeout: float | None, report: Any) -> dict[grid.Job, dict[str, Any]]:
    """Run `todo` on the cluster; `report(row, n_done)` is called as each job's row is written."""
    from distributed import as_completed

    rows: dict[grid.Job, dict[str, Any]] = {}
    with client_for(scheduler, workers) as client, _interrupts_as_keyboard():
        link = getattr(client, "dashboard_link", None)
        n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        print(f"bench: Dask scheduler {client.scheduler.address}, {n} worker(s); dashboard {link}",
              file=sys.stderr, flush=True)
        futures = {client.submit(dask_task, j, timeout, key=task_key(out, j), retries=retries, pure=False): j
                   for j in todo}
        try:
            for fut in as_completed(list(futures)):
                j = futures.pop(fut)
                try:
                    row = store(out, j, fut.result())
                except Exception as err:  # noqa: BLE001 - a failed job is a row, never a lost grid
                    n = attempts(client, fut.key)
                    row = failed_row(out, j, _error_of(err, n), n)
                fut.release()  # its ledger bytes leave the worker's memory once written here
                rows[j] = row
                report(row, len(rows))
        except KeyboardInterrupt:
            client.cancel(list(futures), force=True)
            raise
    return rows


@contextlib.contextmanager
def _interrupts_as_keyboard() -> Iterator[None]:
    """SIGTERM handled as Ctrl-C while the grid runs (the cluster is then closed on the way out)."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    if main:
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt

