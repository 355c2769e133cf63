"""The grid on Dask: the same jobs give the same ledger heads run in this process, on the embedded LocalCluster and
on an external scheduler with two workers started here as processes on loopback; a worker killed mid-grid loses no
job (and, as the control, with rescheduling switched off its job is a failed row); a job past the per-job timeout
is a failed row; a job that fails is retried a bounded number of times, then recorded failed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from forestboard.evaluation import grid

JOBS = [grid.Job("factory", "ours", 42), grid.Job("factory", "greedy", 42), grid.Job("factory", "ours", 43),
        grid.Job("factory", "greedy", 43)]
GRID = ["--scenarios", "factory", "--methods", "ours,greedy", "--seeds", "42-43"]
BIN = Path(sys.executable).parent


def _wait(pred: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


def bench(*args: str, timeout: float = 400) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "forestboard", "bench", *args], capture_output=True, text=True,
                          timeout=timeout)


def heads(out: Path) -> dict[str, str]:
    rows = [json.loads(p.read_text()) for p in sorted((out / "rows").glob("*.json"))]
    return {f"{r['scenario']}-{r['seed']}-{r['method']}": r.get("head_hash", r["status"]) for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The heads of the jobs run one by one in this process, no Dask anywhere."""
    out = tmp_path_factory.mktemp("local")
    for j in JOBS:
        assert grid.run_job(j, str(out))["status"] == "ok"
    return heads(out)


class Cluster:
    """A scheduler and workers, each a process started here, on loopback."""

    def __init__(self, root: Path, workers: int, env: dict[str, str] | None = None) -> None:
        self.file = root / "scheduler.json"
        self.env = {**os.environ, **(env or {})}
        self.procs: list[subprocess.Popen[bytes]] = []
        self.scheduler = self._start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                      "--no-dashboard", "--scheduler-file", str(self.file)], root / "scheduler.log")
        assert _wait(self.file.exists, 60), "the scheduler did not start"
        self.workers = [self._start([str(BIN / "dask"), "worker", "--scheduler-file", str(self.file), "--nthreads",
                                     "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                                    root / f"worker{i}.log") for i in range(workers)]

    def _start(self, argv: list[str], log: Path) -> subprocess.Popen[bytes]:
        with log.open("wb") as f:
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=f, env=self.env)
        self.procs.append(proc)
        return proc

    def stop(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path, 2)
    try:
        yield c
    finally:
        c.stop()


def children(pid: int) -> list[int]:
    """The child processes of `pid`, started by any of its threads."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


@pytest.mark.timeout(900)
def test_local_cluster_and_external_cluster_give_the_heads_of_a_local_run(
        reference: dict[str, str], cluster: Cluster, tmp_path: Path) -> None:
    embedded = bench(*GRID, "--jobs", "2", "--out", str(tmp_path / "embedded"), "--quiet")
    assert embedded.returncode == 0, embedded.stderr
    assert heads(tmp_path / "embedded") == reference
    external = bench(*GRID, "--scheduler", str(cluster.file), "--out", str(tmp_path / "external"))
    assert external.returncode == 0, external.stderr
    assert "2 worker(s)" in external.stderr and "dashboard" in external.stderr
    assert heads(tmp_path / "external") == reference
    again = bench(*GRID, "--scheduler", str(cluster.file), "--out", str(tmp_path / "external"))
    assert "4 of 4 jobs already done" in again.stderr and heads(tmp_path / "external") == reference


def _kill_one_worker_mid_job(cluster: Cluster, out: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "bench", *GRID, "--seeds", "42-45", "--scheduler",
                             str(cluster.file), "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    victim = cluster.workers[0]
    # a worker is mid-job when its job host (a child it started) exists and the grid is not through
    assert _wait(lambda: bool(children(victim.pid)) and len(list((out / "rows").glob("*.json"))) >= 1, 300)
    assert len(list((out / "rows").glob("*.json"))) < 8
    host = children(victim.pid)[0]
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait(timeout=10)
    assert _wait(lambda: not Path(f"/proc/{host}").exists() or "zombie" in Path(f"/proc/{host}/status").read_text()
                 .lower(), 10), "the killed worker's job host outlived it"
    return proc


@pytest.mark.timeout(900)
def test_a_killed_worker_loses_no_job(reference: dict[str, str], cluster: Cluster, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _kill_one_worker_mid_job(cluster, out)
    _out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    got = heads(out)
    assert len(got) == 8 and all(v != "failed" for v in got.values()), err
    assert {k: v for k, v in got.items() if k in reference} == reference


@pytest.mark.timeout(900)
def test_control_without_rescheduling_the_killed_workers_job_is_a_failed_row(tmp_path: Path) -> None:
    c = Cluster(tmp_path, 2, env={"DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
    try:
        out = tmp_path / "out"
        proc = _kill_one_worker_mid_job(c, out)
        _out, err = proc.communicate(timeout=600)
    finally:
        c.stop()
    assert proc.returncode == 1
    rows = [json.loads(p.read_text()) for p in (out / "rows").glob("*.json")]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(rows) == 8 and failed and all("KilledWorker" in r["error"] for r in failed), err


@pytest.mark.timeout(240)
def test_a_job_past_the_timeout_is_a_failed_row_and_the_same_job_without_it_is_not(tmp_path: Path) -> None:
    timed = bench("--scenarios", "medium", "--methods", "ours", "--timeout", "0.5", "--jobs", "1", "--out",
                  str(tmp_path / "a"))
    assert timed.returncode == 1, timed.stderr
    (row,) = [json.loads(p.read_text()) for p in (tmp_path / "a" / "rows").glob("*.json")]
    assert row["status"] == "failed" and row["error"] == "timed out after 0.5 s"
    assert "Traceback" not in timed.stderr
    free = bench("--scenarios", "factory", "--methods", "ours", "--jobs", "1", "--out", str(tmp_path / "b"),
                 "--quiet")
    assert free.returncode == 0 and heads(tmp_path / "b")


@pytest.mark.timeout(240)
def test_a_failing_job_is_retried_a_bounded_number_of_times_then_recorded(tmp_path: Path) -> None:
    """The grid holds a job whose mission raises (a seed the scenario generator refuses is not reachable from
    the command line, so the job is submitted through run_grid); the scheduler's own record says how often it
    ran."""
    script = (
        "import sys, json\n"
        "from pathlib import Path\n"
        "from forestboard.evaluation import grid\n"
        "from forestboard.evaluation.runner import run_grid\n"
        "out = Path(sys.argv[1])\n"
        "rows = run_grid([grid.Job('nowhere', 'ours', 42), grid.Job('factory', 'ours', 42)], out, 1, quiet=True,"
        " retries=int(sys.argv[2]))\n"
        "print(json.dumps(rows))\n"
    )
    for retries in (0, 2):
        done = subprocess.run([sys.executable, "-c", script, str(tmp_path / f"r{retries}"), str(retries)],
                              capture_output=True, text=True, timeout=200)
        assert done.returncode == 0, done.stderr
        bad, good = json.loads(done.stdout.strip().splitlines()[-1])
        assert good["status"] == "ok" and bad["status"] == "failed"
        assert "nowhere" in bad["error"] and f"failed {retries + 1} times" in bad["error"]
        assert bad["attempts"] == retries + 1


DAEMON_SCRIPT = '''
import logging, multiprocessing, subprocess, sys
from distributed import Client, LocalCluster

def daemonic():
    return multiprocessing.current_process().daemon

def mp_child():
    p = multiprocessing.get_context("spawn").Process(target=print, args=("x",))
    try:
        p.start()
        p.join()
        return "started"
    except AssertionError as err:
        return str(err)

def sp_child():
    return subprocess.run([sys.executable, "-c", "pass"]).returncode

def mission(path):
    from forestboard.app.session import run_mission
    return run_mission("factory", 42, "ours", peers="processes", ledger=path).head_hash

if __name__ == "__main__":
    with LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as c, Client(c) as cl:
        print([cl.submit(f, pure=False).result() for f in (daemonic, mp_child, sp_child)])
        print(cl.submit(mission, sys.argv[1], pure=False).result())
'''


@pytest.mark.timeout(400)
def test_robot_processes_run_inside_a_daemonic_worker(reference: dict[str, str], tmp_path: Path) -> None:
    """Dask's workers are daemonic and may not start multiprocessing children; subprocess children are another
    matter, and robot peer processes are those: a processes mission inside a worker gives the in-process head."""
    done = subprocess.run([sys.executable, "-c", DAEMON_SCRIPT, str(tmp_path / "m.mcap")], capture_output=True,
                          text=True, timeout=380)
    assert done.returncode == 0, done.stderr[-2000:]
    flags, head = done.stdout.strip().splitlines()[-2:]
    assert flags == "[True, 'daemonic processes are not allowed to have children', 0]"
    assert head == reference["factory-42-ours"]
