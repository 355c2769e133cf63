"""What the system tests share: a mission's governor and robot peers as real OS processes (the `forestboard`
CLI), bounded waits on observable facts (ledger size, process exit), reading a ledger back, and ending only the
processes a test started, by pid."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from governor.events import decode_event
from ledger import Envelope, LedgerError, open_ledger


def free_endpoint() -> str:
    """`tcp/127.0.0.1:PORT` with a port the kernel just handed out."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def child_pids(pid: int) -> list[int]:
    """The direct children of process `pid` (Linux /proc)."""
    out: list[int] = []
    task_dir = Path(f"/proc/{pid}/task")
    for task in task_dir.iterdir() if task_dir.exists() else ():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def wait_for(pred: Callable[[], bool], timeout: float, every: float = 0.02) -> bool:
    """Poll `pred` until it holds or `timeout` passes (bounded, never a fixed sleep)."""
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() >= deadline:
            return bool(pred())
        time.sleep(every)
    return True


def forestboard(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run one `forestboard` command to completion."""
    return subprocess.run([sys.executable, "-m", "forestboard", *args], capture_output=True, text=True,
                          timeout=timeout)


def read_ledger(path: Path) -> list[Envelope]:
    """The verified prefix of a ledger file (readable while a governor writes it, or after it was killed)."""
    store, _rec = open_ledger(path, "r")
    with store:
        return list(store.read(0, store.head().count))


def read_ledger_count(path: Path) -> int:
    try:
        store, _rec = open_ledger(path, "r")
    except LedgerError:
        return 0
    with store:
        return store.head().count


def events(envs: list[Envelope]) -> list[object]:
    return [decode_event(bytes(e.payload)) for e in envs]


@dataclass
class Mission:
    """A governor process and its robot peer processes, all started (and ended) by one test."""

    scenario: str
    seed: int
    ledger: Path
    endpoint: str
    logs: Path
    robots: tuple[str, ...]
    mission: str
    governor: subprocess.Popen[bytes] | None = None
    peers: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    starts: int = 0

    def start_governor(self, *, resume: bool = False, extra: tuple[str, ...] = ()) -> subprocess.Popen[bytes]:
        self.starts += 1
        args = [sys.executable, "-m", "forestboard", "governor", self.scenario, "--insecure", "--seed",
                str(self.seed), "--ledger", str(self.ledger), "--listen", self.endpoint, "--quiet", *extra]
        if resume:
            args.append("--resume")
        with open(self.logs / f"governor-{self.starts}.out", "wb") as out, \
                open(self.logs / f"governor-{self.starts}.err", "wb") as err:
            self.governor = subprocess.Popen(args, stdout=out, stderr=err)
        return self.governor

    def start_peer(self, robot: str) -> subprocess.Popen[bytes]:
        with open(self.logs / f"peer-{robot}.err", "ab") as err:
            p = subprocess.Popen([sys.executable, "-m", "forestboard", "peer", "--robot", robot, "--insecure",
                                  "--connect", self.endpoint, "--mission", self.mission, "--timeout", "150"],
                                 stdout=subprocess.DEVNULL, stderr=err)
        self.peers[robot] = p
        return p

    def wait_listening(self, timeout: float = 60.0) -> bool:
        """Until the governor has stored the declaration and accepts connections on its endpoint."""
        host, port = self.endpoint.removeprefix("tcp/").rsplit(":", 1)

        def ready() -> bool:
            if self.governor is not None and self.governor.poll() is not None:
                raise AssertionError(f"governor exited {self.governor.returncode}: {self.governor_log()[-800:]}")
            if self.ledger_size() == 0 or not read_ledger_count(self.ledger):
                return False
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                return s.connect_ex((host, int(port))) == 0

        return wait_for(ready, timeout, every=0.05)

    def ledger_size(self) -> int:
        try:
            return self.ledger.stat().st_size
        except FileNotFoundError:
            return 0

    def peer_log(self, robot: str) -> str:
        return (self.logs / f"peer-{robot}.err").read_text(errors="replace")

    def governor_log(self) -> str:
        return (self.logs / f"governor-{self.starts}.err").read_text(errors="replace")

    def pids(self) -> list[subprocess.Popen[bytes]]:
        return ([self.governor] if self.governor is not None else []) + list(self.peers.values())


def sigkill(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL one process this test started, and reap it."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


@contextmanager
def mission_processes(scenario: str, seed: int, workdir: Path) -> Iterator[Mission]:
    """A Mission whose processes are all SIGKILLed (by pid) when the block ends, however it ends."""
    from peers.convert import mission_id
    from sim2d import generate

    scn = generate(scenario, seed)
    logs = workdir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    m = Mission(scenario=scenario, seed=seed, ledger=workdir / "ledger.mcap", endpoint=free_endpoint(), logs=logs,
                robots=tuple(sorted(r.id for r in scn.robots)), mission=mission_id(scenario, seed, "ours"))
    try:
        yield m
    finally:
        for p in m.pids():
            if p.poll() is None:
                p.kill()
        for p in m.pids():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
