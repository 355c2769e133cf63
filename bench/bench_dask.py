"""The Dask engine of `forestboard bench`, measured (numbers printed, nothing asserted).

    python bench/bench_dask.py trivial [--n 200]
        per-job scheduling overhead: N no-op tasks through an embedded LocalCluster of 2 workers configured as bench
        configures it (submitted with keys and retries, collected with as_completed), wall-clock / N; and the
        round trip of one task at a time (median of 30).
    python bench/bench_dask.py compare --baseline TREE [--rounds 3] [grid flags]
        the same grid's wall-clock with this tree's bench (LocalCluster, 2 workers) and with the bench of another
        source tree TREE (e.g. a worktree of the commit before, whose bench used a process pool: `--jobs 2`), runs
        alternating, fresh output folders; medians and their ratio.
    python bench/bench_dask.py kill [--rounds 2] [--at 0.3] [grid flags]
        the same grid on an external cluster (a scheduler and 2 workers started here on loopback), once untouched
        and once with one worker killed (SIGKILL) when a fraction --at of the rows is written; medians, the cost of
        the kill, and whether every job ended ok with the same ledger heads.

Grid flags: --scenarios, --methods, --seeds (default factory; ours,greedy,dart-dag,lip-lp; 42-46)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent


def _noop(i: int) -> int:
    return i


def trivial(n: int) -> None:
    import logging

    from distributed import Client, LocalCluster, as_completed

    t0 = time.monotonic()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.wait_for_workers(2)
        start_s = time.monotonic() - t0
        t1 = time.monotonic()
        futs = [client.submit(_noop, i, key=f"noop-{i}", retries=2, pure=False) for i in range(n)]
        for f in as_completed(futs):
            f.result()
        wall = time.monotonic() - t1
        trips = []
        for i in range(30):
            t = time.monotonic()
            client.submit(_noop, i, key=f"trip-{i}", pure=False).result()
            trips.append(time.monotonic() - t)
    print(f"cluster start (2 workers): {start_s:.2f} s")
    print(f"{n} no-op jobs: {wall:.3f} s wall, {wall / n * 1000:.2f} ms per job (2 workers)")
    print(f"one job at a time: median round trip {statistics.median(trips) * 1000:.2f} ms (30 jobs)")


def _grid(args: argparse.Namespace) -> list[str]:
    return ["--scenarios", args.scenarios, "--methods", args.methods, "--seeds", args.seeds, "--quiet"]


def _bench(argv: list[str], env: dict[str, str] | None = None) -> float:
    t = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "forestboard", "bench", *argv], capture_output=True, text=True,
                          env=env)
    if done.returncode != 0:
        raise SystemExit(f"bench failed: {done.stderr.strip().splitlines()[-1:]}")
    return time.monotonic() - t


def _heads(out: Path) -> dict[str, str]:
    return {p.stem: json.loads(p.read_text()).get("head_hash", "failed") for p in (out / "rows").glob("*.json")}


def compare(args: argparse.Namespace) -> None:
    other = {**os.environ, "PYTHONPATH": str(Path(args.baseline).resolve())}
    ours_s, base_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            base_s.append(_bench([*_grid(args), "--jobs", "2", "--out", f"{tmp}/base{r}"], env=other))
            ours_s.append(_bench([*_grid(args), "--jobs", "2", "--out", f"{tmp}/dask{r}"]))
            same = _heads(Path(f"{tmp}/base{r}")) == _heads(Path(f"{tmp}/dask{r}"))
            print(f"round {r + 1}: baseline {base_s[-1]:.1f} s, LocalCluster {ours_s[-1]:.1f} s, same heads {same}")
    b, o = statistics.median(base_s), statistics.median(ours_s)
    print(f"median: baseline (--jobs 2) {b:.1f} s, LocalCluster (2 workers) {o:.1f} s, ratio {o / b:.2f}")


def _cluster(root: Path) -> tuple[Path, list[subprocess.Popen[bytes]]]:
    file = root / "scheduler.json"
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(file)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    deadline = time.monotonic() + 60
    while not file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    procs += [subprocess.Popen([str(BIN / "dask"), "worker", "--scheduler-file", str(file), "--nthreads", "1",
                                "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
    return file, procs


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=30)


def _one_kill_run(args: argparse.Namespace, root: Path, kill: bool) -> tuple[float, dict[str, str]]:
    root.mkdir(parents=True)
    file, procs = _cluster(root)
    out = root / "out"
    try:
        t = time.monotonic()
        log = (root / "bench.log").open("w")
        proc = subprocess.Popen([sys.executable, "-m", "forestboard", "bench", *_grid(args), "--scheduler", str(file),
                                 "--out", str(out)], stdout=subprocess.DEVNULL, stderr=log)
        lo, hi = (int(x) for x in args.seeds.split("-"))
        total = len(args.methods.split(",")) * (hi - lo + 1)
        while kill and proc.poll() is None:
            if (out / "rows").is_dir() and len(list((out / "rows").glob("*.json"))) >= args.at * total:
                os.kill(procs[1].pid, signal.SIGKILL)
                break
            time.sleep(0.05)
        proc.wait()
        log.close()
        if proc.returncode != 0:
            raise SystemExit(f"bench failed: {(root / 'bench.log').read_text()[-500:]}")
        return time.monotonic() - t, _heads(out)
    finally:
        _stop(procs)


def kill(args: argparse.Namespace) -> None:
    plain, killed = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            s, h0 = _one_kill_run(args, Path(tmp) / f"plain{r}", kill=False)
            plain.append(s)
            s, h1 = _one_kill_run(args, Path(tmp) / f"kill{r}", kill=True)
            killed.append(s)
            ok = h0 == h1 and "failed" not in h1.values()
            print(f"round {r + 1}: untouched {plain[-1]:.1f} s, worker killed at {args.at:.0%} {killed[-1]:.1f} s, "
                  f"{len(h1)} jobs, all ok with the same heads: {ok}")
    p, k = statistics.median(plain), statistics.median(killed)
    print(f"median: untouched {p:.1f} s, one of 2 workers killed {k:.1f} s, ratio {k / p:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("trivial", "compare", "kill"))
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--at", type=float, default=0.3)
    ap.add_argument("--baseline", help="compare: a source tree whose bench is the baseline")
    ap.add_argument("--scenarios", default="factory")
    ap.add_argument("--methods", default="ours,greedy,dart-dag,lip-lp")
    ap.add_argument("--seeds", default="42-46", help="a range LO-HI")
    args = ap.parse_args()
    if args.what == "trivial":
        trivial(args.n)
    elif args.what == "compare":
        if not args.baseline:
            raise SystemExit("compare needs --baseline TREE")
        compare(args)
    else:
        kill(args)


if __name__ == "__main__":
    main()
