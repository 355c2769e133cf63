"""Benchmark: wall time of the read-only commands on a tiny ledger, whole process, median of the runs.

A tiny ledger (a synthetic mission of ~200 events) makes the command's own work negligible, so what is timed is
start-up: the interpreter, the imports the command needs, argument parsing and opening the file. The target is
≤ 0.25 s for `replay`, `audit`, `info` and `diff`. `python -c pass` is shown as the floor. With `--imports`, the
slowest imports of each command (`python -X importtime`, cumulative µs) are listed too.

A script, not a test: on a shared machine read the medians, and compare trees in the same minutes
(`--root` times another checkout of the project on the same ledger).

    python bench/bench_startup.py [--runs 7] [--root DIR] [--imports]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import synthetic  # bench/synthetic.py, shared with the tests
from governor.service.journal import Journal
from ledger import MCAPStore

ROOT = Path(__file__).resolve().parents[1]


def tiny_ledger(path: Path) -> int:
    with MCAPStore.create(path) as store:
        j = Journal(store, snapshot_every=50)
        j.append([synthetic.declaration(nodes=12, robots=2, seed=2)], 0)
        for e in synthetic.drive(j.state, seed=2, max_events=200):
            j.append([e], 0)
    return j.state.version


def wall(argv: list[str], env: dict[str, str], cwd: str, runs: int) -> tuple[float, float, int]:
    """Median wall time, median CPU time (user + system of the child: what a loaded machine does not inflate),
    and the last exit code."""
    times, cpu, code = [], [], 0
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        proc = subprocess.run(argv, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        code = proc.returncode
    return statistics.median(times), statistics.median(cpu), code


def slowest_imports(argv: list[str], env: dict[str, str], cwd: str, n: int = 6) -> list[str]:
    proc = subprocess.run([argv[0], "-X", "importtime", *argv[1:]], env=env, cwd=cwd, capture_output=True, text=True)
    rows = []
    for line in proc.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            name = parts[2].rstrip()
            if len(name) - len(name.lstrip()) <= 3:  # top-level imports and their direct children
                rows.append((int(parts[1]), name.strip()))
    return [f"{us / 1000:6.1f} ms  {name}" for us, name in sorted(rows, reverse=True)[:n]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout to time (default: this one)")
    ap.add_argument("--imports", action="store_true", help="also list each command's slowest imports")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        ledger = Path(tmp) / "tiny.mcap"
        n = tiny_ledger(ledger)
        env = {"PYTHONPATH": str(args.root.resolve()), "PATH": os.environ.get("PATH", "/usr/bin:/bin")}
        print(f"tiny ledger: {n} events, {ledger.stat().st_size} bytes; tree {args.root}; median of {args.runs}")
        floor, floor_cpu, _ = wall([sys.executable, "-c", "pass"], env, tmp, args.runs)
        print(f"  {'':<34} {'wall':>10} {'cpu':>10}")
        print(f"  {'python -c pass':<34} {floor * 1000:7.1f} ms {floor_cpu * 1000:7.1f} ms")
        for command in (["replay"], ["audit"], ["info"], ["diff", "0", str(n)], ["--version"]):
            argv = [sys.executable, "-m", "forestboard", *command[:1], *([str(ledger)] if command != ["--version"]
                                                                         else []), *command[1:]]
            median, cpu, code = wall(argv, env, tmp, args.runs)
            label = "forestboard " + " ".join(command[:1] + ["tiny.mcap"] * (command != ["--version"]) + command[1:])
            verdict = "" if code == 0 else f"   (exit {code})"
            target = "  target <= 250 ms" if command[0] != "--version" else ""
            print(f"  {label:<34} {median * 1000:7.1f} ms {cpu * 1000:7.1f} ms{target}{verdict}")
            if args.imports and code == 0:
                for line in slowest_imports(argv, env, tmp):
                    print(f"      {line}")


if __name__ == "__main__":
    main()
