"""Where a grid job runs on a Dask worker: a job host, one child interpreter per worker thread, started with
`subprocess` and kept for the next job (the mission stack is imported once, as the old process pool did).

Why a child and not the worker itself:
- a per-job timeout needs something that can be killed: a job that runs past `timeout` seconds has its host
  killed (and a fresh one started for the next job) and becomes a failed row "timed out after N s";
- Dask's worker processes are daemonic (`distributed.worker.daemon: True`, the default under a nanny), and a
  daemonic process may not start `multiprocessing` children ("daemonic processes are not allowed to have
  children"). `subprocess` is not bound by that rule, and the job host itself is an ordinary process, so whatever
  a job starts — robot peer processes (forestboard.app.launch starts them with subprocess.Popen), a process pool —
  works on any worker, with no change to the worker's configuration (a mission with robot peer processes run
  directly in a daemonic worker works too and gives the in-process head; a multiprocessing child there is refused:
  tests/bench/test_bench_dask.py);
- a worker killed mid-job takes its job host with it: the host watches its parent and exits when the parent is
  gone, so no orphan keeps writing a ledger the rescheduled job writes again.

Each job writes into a scratch folder on the worker; the task returns the row and the job's files (the ledger and
its run sidecar) as bytes, and the grid's client writes them into the output folder (forestboard.evaluation.cluster),
so workers on other hosts need no shared file system. The protocol with the host is one JSON line per job on its
stdin and one JSON line (the row) on a private copy of its stdout; the job's own output goes to stderr."""

from __future__ import annotations

import dataclasses
import json
import os
import selectors
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, TextIO

from forestboard.evaluation import grid


class JobFailed(Exception):
    """A job that ended as a failed row (raised on the worker so that Dask retries it, a bounded number of times)."""


class JobHost:
    """A child interpreter that runs grid jobs one at a time."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen[str] | None = None

    def _alive(self) -> subprocess.Popen[str]:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = subprocess.Popen([sys.executable, "-m", "forestboard.evaluation.jobhost"],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1)
        return self.proc

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.proc = None

    def run(self, job: grid.Job, out: str, timeout: float | None) -> dict[str, Any]:
        """Run `job` with its files under `out`; its row (a failed row on a timeout or when the host died)."""
        proc = self._alive()
        assert proc.stdin is not None and proc.stdout is not None
        t0 = time.monotonic()
        try:
            proc.stdin.write(json.dumps({"job": dataclasses.asdict(job), "out": out}) + "\n")
            proc.stdin.flush()
        except OSError:
            self.kill()
            return _failed(job, "the job process could not be started", t0)
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            ready = sel.select(timeout)
        if not ready:
            self.kill()
            return {**_failed(job, f"timed out after {timeout:g} s", t0), "timed_out": True}
        line = proc.stdout.readline()
        if not line:
            code = proc.wait()
            self.proc = None
            return _failed(job, f"the job process died (exit code {code})", t0)
        row: dict[str, Any] = json.loads(line)
        return row


def _failed(job: grid.Job, error: str, t0: float) -> dict[str, Any]:
    return {**job.row(), "status": "failed", "error": error, "wall_s": round(time.monotonic() - t0, 3)}


_local = threading.local()


def _host() -> JobHost:
    host: JobHost | None = getattr(_local, "host", None)
    if host is None:
        host = _local.host = JobHost()
    return host


def job_files(out: Path, job: grid.Job) -> dict[str, bytes]:
    """The files `job` wrote under `out` (its ledger and run sidecar), by path relative to `out`."""
    lp = grid.ledger_path(out, job)
    return {str(p.relative_to(out)): p.read_bytes() for p in (lp, Path(f"{lp}.run.json")) if p.exists()}


def dask_task(job: grid.Job, timeout: float | None) -> dict[str, Any]:
    """The Dask task of one grid job: {"row": row, "files": {relative path: bytes}}. A job that fails raises
    JobFailed (Dask retries it); a job that timed out is returned as its failed row (a retry would time out too)."""
    scratch = tempfile.mkdtemp(prefix="forestboard-job-")
    try:
        row = _host().run(job, scratch, timeout)
        if row.get("status") != "ok" and not row.get("timed_out"):
            raise JobFailed(str(row.get("error", "failed")))
        return {"row": row, "files": job_files(Path(scratch), job) if row.get("status") == "ok" else {}}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _watch_parent(parent: int) -> None:
    """Exit at once when the process that started this host is gone (a killed worker)."""
    while os.getppid() == parent:
        time.sleep(0.2)
    os._exit(3)


def main() -> None:
    """The job host's loop: one JSON request per stdin line, one row per line on the protocol channel."""
    from forestboard.runtime import tune_gc

    proto: TextIO = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # whatever a job prints goes to stderr, never into the protocol
    tune_gc()
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    for line in sys.stdin:
        req = json.loads(line)
        row = grid.run_job(grid.Job(**req["job"]), req["out"])
        proto.write(json.dumps(row, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
