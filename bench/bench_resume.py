"""How long a governor restarted with `--resume` takes to serve its mission again, while its robot peers wait.

A factory seed-42 lockstep mission runs as processes (the governor listening on a free loopback port, one
`forestboard peer` per robot). The governor is SIGKILLed at a point of the mission and started again with
`--resume` on the same ledger and endpoint. Measured from the restart:

- listen: until the endpoint accepts TCP connections again (the governor's bus is up; the resume fold follows),
- serving: until the resumed governor's range queryable answers a query (what a peer's catch-up needs),
- reconnected: until the ledger grows past what the killed governor had stored — the re-announced epoch was
  answered by every robot (lockstep waits for all of them), so every robot was back.

Kill points: `start` (right after the declaration, while the peers are still starting) and `mid` (a third into the
mission). Run: python bench/bench_resume.py [--runs N] [--at start,mid]. Numbers are wall-clock on this machine;
nothing here enters a ledger."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from forestboard.app.session import free_port
from governor import keyspace as keys, messages
from ledger import LedgerError, open_ledger
from peers.bus.zenoh import ZenohBus, zenoh_config
from peers.convert import mission_id
from sim2d import generate


def count(path: Path) -> int:
    try:
        store, _rec = open_ledger(path, "r")
    except (LedgerError, OSError):
        return 0
    with store:
        return store.head().count


def wait(pred: Callable[[], bool], timeout: float, every: float = 0.01) -> float | None:
    """Seconds until `pred` held (None after `timeout`)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return time.monotonic() - t0
        time.sleep(every)
    return None


def accepts(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def one_run(at: str, work: Path) -> dict[str, float | None]:
    scn = generate("factory", 42)
    mission = mission_id("factory", 42, "ours")
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    ledger = work / f"resume-{at}-{port}.mcap"
    py = [sys.executable, "-m", "forestboard"]
    gov_args = [*py, "governor", "factory", "--insecure", "--seed", "42", "--ledger", str(ledger), "--listen", ep,
                "--quiet"]
    procs: list[subprocess.Popen[bytes]] = []
    log = open(work / f"resume-{at}-{port}.log", "wb")  # noqa: SIM115 - closed in finally
    try:
        gov = subprocess.Popen(gov_args, stdout=subprocess.DEVNULL, stderr=log)
        procs.append(gov)
        assert wait(lambda: count(ledger) >= 1 and accepts(port), 60) is not None, "governor never listened"
        for r in scn.robots:
            procs.append(subprocess.Popen([*py, "peer", "--robot", r.id, "--insecure", "--connect", ep,
                                           "--mission", mission, "--timeout", "300"], stdout=subprocess.DEVNULL, stderr=log))
        if at == "mid":
            assert wait(lambda: count(ledger) >= 1200, 240) is not None, "mission never reached the kill point"
        os.kill(gov.pid, signal.SIGKILL)
        gov.wait()
        stored = count(ledger)
        t0 = time.monotonic()
        gov2 = subprocess.Popen([*gov_args, "--resume"], stdout=subprocess.DEVNULL, stderr=log)
        procs.append(gov2)
        since = lambda ok: None if ok is None else time.monotonic() - t0  # noqa: E731
        listen = since(wait(lambda: accepts(port), 60))
        probe = ZenohBus(zenoh_config(mode="peer", connect=[ep]), wait=30.0)
        try:
            req = messages.encode(messages.RangeRequest(start=0, stop=1))
            serving = since(wait(lambda: bool(probe.query(keys.range_key(mission), req, timeout=0.5)), 60,
                                 every=0.0))
        finally:
            probe.close()
        grown = since(wait(lambda: count(ledger) > stored, 120))
        return {"listen": listen, "serving": serving, "reconnected": grown}
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
        log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--at", default="start,mid")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for at in args.at.split(","):
            rows = [one_run(at, Path(tmp)) for _ in range(args.runs)]
            for key in ("listen", "serving", "reconnected"):
                vals = [r[key] for r in rows]
                done = [v for v in vals if v is not None]
                shown = " ".join("-" if v is None else f"{v:.2f}" for v in vals)
                med = f"{statistics.median(done):.2f} s" if done else "-"
                print(f"kill at {at:5s}  {key:11s} median {med:>8s}   runs: {shown}")


if __name__ == "__main__":
    main()
