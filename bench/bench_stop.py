"""Benchmark: Ctrl-C and SIGTERM end every long-running command cleanly, over and over, on a loaded machine.

Each round starts one target — `run` (governor and robot processes), `governor`, `peer`, `router` or `view` —
lets it work for a random while, sends it SIGINT or SIGTERM (to its pid alone, as `timeout -s INT` does), and
checks: it exits within the limit (5 s), with 130 for SIGINT and 143 for SIGTERM, one line on stderr and no
traceback, its ledger (run, governor) still replays, and no process it started outlives it. Printed: one line
per round, then per target the median and the worst time to exit and the number of failures. Exit 1 when any
round failed.

    python bench/bench_stop.py [--repeat 20] [--targets run,governor,peer,router,view] [--limit 5]

A script, not a test (tests/system/test_stops_cleanly.py runs a few rounds in the suite): the machine decides
the times; it is the failures, over many rounds, that matter.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FB = [sys.executable, "-m", "forestboard"]
TARGETS = ("run", "governor", "peer", "router", "view")
EXPECTED = {signal.SIGINT: 130, signal.SIGTERM: 143}
# the lines a participant prints every 5 s while it waits (forestboard.app.waiting), apart from the stop's one line
WAIT_NOTE = re.compile(r"waiting for |looking for a mission|has not moved for |no ledger event for ")


class Round:
    """One round: the target, the signal sent, how long it took to exit, its exit code, what went wrong."""

    def __init__(self, target: str, sig: signal.Signals) -> None:
        self.target, self.sig = target, sig
        self.seconds = 0.0
        self.code: int | None = None
        self.problems: list[str] = []
        self.skipped = False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def descendants(pid: int) -> set[int]:
    """Every live process below `pid` (from /proc's children lists)."""
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tasks:
            try:
                kids = Path(f"/proc/{p}/task/{t}/children").read_text().split()
            except OSError:
                continue
            for k in map(int, kids):
                if k not in out:
                    out.add(k)
                    todo.append(k)
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def spawn(args: list[str], cwd: Path, log: Path) -> subprocess.Popen[bytes]:
    with log.open("wb") as err:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([*FB, *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=err)


def grown(ledger: Path) -> object:
    """A readiness check: the ledger has grown past its first append (the declaration): epochs are running, so
    every participant has started."""
    first: list[int] = []

    def check() -> bool:
        if not ledger.exists() or ledger.stat().st_size == 0:
            return False
        if not first:
            first.append(ledger.stat().st_size)
        return ledger.stat().st_size > first[0] + 5_000

    return check


def wait_for(predicate: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


def one_round(target: str, sig: signal.Signals, work: Path, limit: float, finished: Path,
              scenario: str = "medium") -> Round:
    """Start `target` (and what it needs), signal it after a random while, check how it ended."""
    r = Round(target, sig)
    helpers: list[subprocess.Popen[bytes]] = []
    ledger = work / "l.mcap"
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    try:
        if target == "run":
            proc = spawn(["run", scenario, "--insecure", "--quiet", "--ledger", str(ledger)], work, work / "t.err")
            ready = grown(ledger)
        elif target == "governor":
            proc = spawn(["governor", scenario, "--seed", "42", "--insecure", "--quiet", "--listen", ep, "--ledger",
                          str(ledger), "--join-timeout", "15"], work, work / "t.err")
            helpers = [spawn(["peer", "--robot", f"r{i:02d}", "--insecure", "--connect", ep, "--timeout", "120"],
                             work, work / f"p{i}.err") for i in range(1, 4)]
            ready = grown(ledger)
        elif target == "peer":
            helpers = [spawn(["governor", scenario, "--seed", "42", "--insecure", "--quiet", "--listen", ep,
                              "--ledger", str(ledger), "--join-timeout", "15"], work, work / "g.err")]
            proc = spawn(["peer", "--robot", "r01", "--insecure", "--connect", ep, "--timeout", "120"], work,
                         work / "t.err")
            ready = grown(ledger)
        elif target == "router":
            proc = spawn(["router", "--insecure", "--listen", ep], work, work / "t.err")
            ready = lambda: (work / "t.err").stat().st_size > 0  # noqa: E731  # it says it listens
        else:
            proc = spawn(["view", str(finished), "--port", str(port)], work, work / "t.err")
            ready = lambda: b"serving" in (work / "t.err").read_bytes()  # noqa: E731
        if not wait_for(ready, 120):
            r.problems.append("never became ready")
        time.sleep(random.uniform(0.0, 2.0))
        if proc.poll() is not None:  # its mission ended first: nothing was signalled, the round does not count
            r.code, r.skipped = proc.returncode, True
            return r
        kids = descendants(proc.pid)
        t0 = time.monotonic()
        proc.send_signal(sig)
        try:
            r.code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            r.problems.append("still alive after 60 s")
            proc.kill()
            r.code = proc.wait()
        r.seconds = time.monotonic() - t0
        _check(r, limit, kids, work, ledger if target in ("run", "governor") else None)
    finally:
        for h in helpers:
            if h.poll() is None:
                h.kill()
            h.wait()
    return r


def _check(r: Round, limit: float, kids: set[int], work: Path, ledger: Path | None) -> None:
    if r.seconds > limit:
        r.problems.append(f"took {r.seconds:.1f} s")
    err = (work / "t.err").read_text(errors="replace")
    if r.code != EXPECTED[r.sig]:
        r.problems.append(f"exit {r.code}: {' | '.join(err.strip().splitlines()[-3:])}")
    lines = [x for x in err.strip().splitlines() if ": --insecure: " not in x and not x.startswith(("router ",
                                                                                                   "serving "))
             and not WAIT_NOTE.search(x)]  # what a slow start is waiting for (every 5 s) is not the stop's line
    if "Traceback" in err or len(lines) > 1:
        r.problems.append("stderr: " + " | ".join(lines[-3:]))
    left = [k for k in kids if alive(k)]
    if left:
        r.problems.append(f"{len(left)} orphan(s)")
        for k in left:
            os.kill(k, signal.SIGKILL)
    if ledger is not None:
        done = subprocess.run([*FB, "replay", str(ledger)], capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            r.problems.append(f"replay exit {done.returncode}: {done.stderr.strip()[:120]}")


def finished_ledger(where: Path) -> Path:
    path = where / "done.mcap"
    subprocess.run([*FB, "run", "factory", "--peers", "inproc", "--quiet", "--ledger", str(path)], check=True,
                   stdout=subprocess.DEVNULL)
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=20, help="rounds per target (default 20)")
    ap.add_argument("--targets", default=",".join(TARGETS), help=f"comma-separated, of {', '.join(TARGETS)}")
    ap.add_argument("--limit", type=float, default=5.0, help="seconds a command may take to end (default 5)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the random waits and signal choice")
    args = ap.parse_args()
    random.seed(args.seed)
    targets = [t for t in args.targets.split(",") if t]
    rounds: list[Round] = []
    with tempfile.TemporaryDirectory(prefix="fb-stop-") as tmp:
        finished = finished_ledger(Path(tmp))
        for k in range(args.repeat):
            for target in targets:
                work = Path(tmp) / f"{target}-{k}"
                work.mkdir()
                sig = (signal.SIGINT, signal.SIGTERM)[k % 2]
                r = one_round(target, sig, work, args.limit, finished)
                rounds.append(r)
                verdict = "skipped (it ended before the signal)" if r.skipped else (
                    "ok" if not r.problems else "FAIL: " + "; ".join(r.problems))
                print(f"{target:<9} {sig.name:<8} exit {r.code}  {r.seconds:5.2f} s  {verdict}", flush=True)
    print()
    failed = 0
    for target in targets:
        mine = [r for r in rounds if r.target == target and not r.skipped]
        bad = sum(1 for r in mine if r.problems)
        failed += bad
        times = [r.seconds for r in mine] or [0.0]
        print(f"{target:<9} rounds {len(mine):>3}  exit time median {statistics.median(times):.2f} s, "
              f"worst {max(times):.2f} s  failures {bad}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
