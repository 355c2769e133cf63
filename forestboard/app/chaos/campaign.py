"""One fault schedule against one live mission: the router layout with keys, every participant a real process
that reaches the router only through its own toxic proxy (forestboard.app.chaos.proxy), and the schedule's faults
applied by a nemesis loop (Jepsen's word): each fault starts when the ledger reaches its seq — a point in the
mission's progress, the same in every run of a lockstep mission whatever the machine's load — and ends its
duration (wall seconds: leases and grace periods are wall time) later.

What it records, for the independent checker (forestboard.app.chaos.checker) and nothing else: the ledger, the
schedule (JSON beside it), each process's exit code, each robot's replica head as it reported it when it stopped
(`peer --head-out`, `head-ID.json`), and the wall times. Faults that end a process (kill) or
stop one (pause) act on the process by its pid; faults on a link act on the proxy in front of it. A killed
governor is restarted with `--resume`, a killed router on the same port, each after the fault's duration; a
killed robot stays dead. The run is bounded: a mission still going `bound_s` after it started is ended and
recorded as hung. Every process and proxy it started is ended by pid (or closed) when the run ends."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from forestboard.app.chaos.proxy import ToxicProxy
from forestboard.app.chaos.schedule import Fault, Schedule

ROBOT_EXIT_WAIT_S = 30.0  # how long robots may take to exit once the governor ended the mission


@dataclass
class Outcome:
    """What one schedule's run left: exit codes by participant, whether it hung, wall times."""

    ledger: Path
    exits: dict[str, int | None] = field(default_factory=dict)
    hung: bool = False
    wall_s: float = 0.0
    robots_exit_s: dict[str, float] = field(default_factory=dict)  # after the governor ended, by robot
    faults_applied: int = 0  # faults started before the mission ended


def free_port() -> int:
    """A loopback port the kernel just handed out."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def make_keys(directory: Path, scenario: str, seed: int) -> None:
    """`forestboard keys DIR SCENARIO --seed N` (once per campaign and scenario)."""
    made = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(directory), scenario, "--seed",
                           str(seed), "--method", "ours"], capture_output=True, text=True, timeout=120)
    if made.returncode != 0:
        raise RuntimeError(f"forestboard keys: {made.stderr.strip()[-300:]}")


class Mission:
    """The processes and proxies of one chaos mission."""

    def __init__(self, schedule: Schedule, keys: Path, out: Path, robots: tuple[str, ...]) -> None:
        self.schedule, self.keys, self.out, self.robots = schedule, keys, out, robots
        self.ledger = out / "ledger.mcap"
        self.router_ep = f"tls/127.0.0.1:{free_port()}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.proxies: dict[str, ToxicProxy] = {}
        self.starts: dict[str, int] = {}
        self.active: dict[tuple[str, str], int] = {}  # (kind, target) -> faults of that kind under way on it

    def _popen(self, name: str, args: list[str]) -> None:
        self.starts[name] = self.starts.get(name, 0) + 1
        with open(self.out / f"{name}-{self.starts[name]}.err", "wb") as err:
            self.procs[name] = subprocess.Popen([sys.executable, "-m", "forestboard", *args],
                                                stdout=subprocess.DEVNULL, stderr=err)

    def via(self, name: str) -> str:
        """The endpoint `name` connects to: its own proxy in front of the router."""
        return f"tls/{self.proxies[name].endpoint}"

    def start_router(self) -> None:
        self._popen("router", ["router", "--keys", str(self.keys / "router"), "--listen", self.router_ep])

    def start_governor(self, resume: bool = False) -> None:
        s = self.schedule
        self._popen("governor", ["governor", s.scenario, "--seed", str(s.seed), "--keys", str(self.keys / "governor"),
                                 "--connect", self.via("governor"), "--ledger", str(self.ledger), "--quiet",
                                 "--join-timeout", "120", *(["--resume"] if resume else [])])

    def start(self, robot_timeout_s: float) -> None:
        """The router, one proxy per participant, the governor and every robot."""
        self.start_router()
        port = int(self.router_ep.rsplit(":", 1)[1])
        for name in ("governor", *self.robots):
            self.proxies[name] = ToxicProxy(("127.0.0.1", port))
        self.start_governor()
        for r in self.robots:
            self._popen(r, ["peer", "--robot", r, "--keys", str(self.keys / r), "--connect", self.via(r),
                            "--timeout", f"{robot_timeout_s:.0f}", "--head-out", str(self.out / f"head-{r}.json")])

    def begin(self, kind: str, target: str, fn: Callable[[], None]) -> Callable[[], None]:
        """`fn` as a fault's start: done only when no fault of that kind is under way on that target already."""
        def start() -> None:
            n = self.active.get((kind, target), 0)
            self.active[(kind, target)] = n + 1
            if n == 0:
                fn()
        return start

    def finish(self, kind: str, target: str, fn: Callable[[], None]) -> Callable[[], None]:
        """`fn` as a fault's end: done only when the last overlapping fault of that kind on that target ends."""
        def end() -> None:
            n = self.active[(kind, target)] - 1
            self.active[(kind, target)] = n
            if n == 0:
                fn()
        return end

    def restart(self, name: str) -> None:
        """Start the killed governor (with --resume) or router again, unless an earlier restart already did."""
        p = self.procs.get(name)
        if p is None or p.poll() is not None:
            self.start_governor(resume=True) if name == "governor" else self.start_router()

    def signal(self, name: str, sig: signal.Signals) -> None:
        """Send `sig` to `name`'s current process, if it runs."""
        p = self.procs.get(name)
        if p is not None and p.poll() is None:
            os.kill(p.pid, sig)

    def end(self) -> None:
        """SIGCONT and SIGKILL every process still running (by pid), close every proxy."""
        for p in self.procs.values():
            if p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
                p.kill()
        for p in self.procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        for proxy in self.proxies.values():
            proxy.close()


def actions(m: Mission, f: Fault) -> tuple[Callable[[], None], Callable[[], None] | None]:
    """One fault's start and end (None: a killed robot stays dead). Overlapping faults of one kind on one target
    nest: the first to start does it, the last to end undoes it."""
    if f.kind == "kill":
        kill = partial(m.signal, f.target, signal.SIGKILL)
        return kill, partial(m.restart, f.target) if f.target in ("governor", "router") else None
    do: Callable[[], None]
    undo: Callable[[], None]
    if f.kind == "pause":
        do, undo = partial(m.signal, f.target, signal.SIGSTOP), partial(m.signal, f.target, signal.SIGCONT)
    else:
        proxy = m.proxies[f.target]
        pairs: dict[str, tuple[Callable[[], None], Callable[[], None]]] = {
            "partition": (proxy.down, proxy.up),
            "stall": (partial(proxy.set, stalled=True), partial(proxy.set, stalled=False)),
            "slow": (partial(proxy.set, latency_s=f.latency_s, bandwidth=f.bandwidth),
                     partial(proxy.set, latency_s=0.0, unlimited=True)),
        }
        do, undo = pairs[f.kind]
    return m.begin(f.kind, f.target, do), m.finish(f.kind, f.target, undo)


def _ledger_count(m: Mission) -> int:
    from ledger import LedgerError, open_ledger

    try:
        store, _rec = open_ledger(m.ledger, "r")
    except (LedgerError, OSError):
        return 0
    with store:
        return store.head().count


def _governor_done(m: Mission) -> bool:
    g = m.procs["governor"]
    return g.poll() is not None and g.returncode == 0


def _robots_exit(m: Mission, robots: tuple[str, ...], wait_s: float) -> dict[str, float]:
    """Wait up to `wait_s` for the robots to exit; how long after the wait began each one did."""
    t0 = time.monotonic()
    took: dict[str, float] = {}
    while len(took) < len(robots) and time.monotonic() - t0 < wait_s:
        for r in robots:
            if r not in took and m.procs[r].poll() is not None:
                took[r] = round(time.monotonic() - t0, 2)
        time.sleep(0.05)
    return took


def run_schedule(schedule: Schedule, keys: Path, out: Path, robots: tuple[str, ...], bound_s: float) -> Outcome:
    """Run one mission under `schedule`, its files in `out`; ended as hung `bound_s` after it started."""
    out.mkdir(parents=True, exist_ok=True)
    schedule.write(out / "schedule.json")
    m = Mission(schedule, keys, out, robots)
    outcome = Outcome(ledger=m.ledger)
    t0 = time.monotonic()
    try:
        m.start(robot_timeout_s=bound_s + 120)
        _nemesis(m, schedule, outcome, t0 + bound_s)
        outcome.hung = not _governor_done(m)
        outcome.robots_exit_s = _robots_exit(m, robots, ROBOT_EXIT_WAIT_S)
        outcome.exits = {name: p.poll() for name, p in m.procs.items()}
    finally:
        m.end()
        outcome.wall_s = time.monotonic() - t0
    return outcome


def _nemesis(m: Mission, schedule: Schedule, outcome: Outcome, deadline: float) -> None:
    """Start each fault when the ledger reaches its seq, end it its duration later, until the mission ends (or
    `deadline`); faults whose seq the mission never reached are not applied."""
    starts = sorted((f.at_seq, i) for i, f in enumerate(schedule.faults))
    ends: list[tuple[float, int, Callable[[], None]]] = []
    while not _governor_done(m) and time.monotonic() < deadline:
        count = _ledger_count(m) if starts else 0
        while starts and starts[0][0] <= count:
            i = starts.pop(0)[1]
            begin, finish = actions(m, schedule.faults[i])
            begin()
            outcome.faults_applied += 1
            if finish is not None:
                ends.append((time.monotonic() + schedule.faults[i].duration_s, i, finish))
        ends.sort(key=lambda e: (e[0], e[1]))
        while ends and ends[0][0] <= time.monotonic():
            ends.pop(0)[2]()
        time.sleep(0.1)
