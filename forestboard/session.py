"""Running one mission end to end: the composition root wires scenario → declaration → ledger → governor
service → robot peers (threads over the in-memory bus, or OS processes over Zenoh) → independent audit.

The ledger is written through the journal to an MCAP file (snapshots every 1,000 events); decision wall-clock
time, which never enters the ledger, goes to a sidecar `<ledger>.run.json` that `forestboard audit --metrics`
reads. In-process peers share one cost-grid cache (robots holding the same belief plan on the same grid; see
sim2d.planner) and the decoding of the ledger frames they are all handed (each still checks the chain itself;
see peers.replica). Processes mode starts the governor in this process, listening on a free loopback port, and one
`forestboard peer` process per robot; every child is ended by its pid when the run ends or fails.

Processes are secure by default: the run makes a key directory next to its ledger (`<ledger stem>.keys/`, see
`forestboard keys`), the governor listens over mutual TLS with the access-control rules on its own session (it
is the one the robots connect to, in client mode) and signs every publication; each robot process gets
`--keys`, so it holds only its own identity and applies only signed envelopes. `secure=False` (`--insecure`)
keeps plain loopback TCP without keys or signatures."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from forestboard.errors import UserError
from forestboard.methods import Method, method
from governor.journal import Journal, ledger_schema
from governor.service import GovernorService, Progress
from governor.state import state_digest
from ledger import MCAPStore
from peers.bus_memory import MemoryNetwork
from peers.convert import declare
from peers.replica import DecodedFrames
from peers.runner import PeerRunner
from replay.auditor import audit_ledger
from replay.metrics import Metrics
from sim2d import NAMES, Scenario, Sim2dError, generate
from sim2d.planner import GridCache


@dataclass
class RunResult:
    scenario: str
    seed: int
    method: str
    peers: str
    mode: str
    ledger: str
    events: int
    version: int
    head_hash: str
    state_digest: str
    processes: int
    metrics: Metrics
    stats: dict[str, Any]
    security: str = "in-process (no network)"

    def summary(self) -> dict[str, Any]:
        m = self.metrics
        return {
            "scenario": self.scenario, "seed": self.seed, "method": self.method, "peers": self.peers,
            "mode": self.mode, "ledger": self.ledger, "events": self.events, "version": self.version,
            "head_hash": self.head_hash, "state_digest": self.state_digest, "processes": self.processes,
            "security": self.security,
            "metrics": {
                "raw_completion": m.raw_completion, "safe_completion": m.safe_completion, "invalid": m.invalid,
                "lock_violations": m.lock_violations, "duplicates": m.duplicates, "abandoned": m.abandoned,
                "disruption_events": m.disruption_events, "decision_time_s": m.decision_time_s,
                "epochs": m.epochs, "candidate_evals": m.candidate_evals,
            },
        }


def scenario_or_error(name: str, seed: int) -> Scenario:
    try:
        return generate(name, seed)
    except Sim2dError as err:
        raise UserError(f"{err} (valid scenarios: {', '.join(NAMES)})") from None


def method_or_error(name: str) -> Method:
    try:
        return method(name)
    except KeyError as err:
        raise UserError(str(err.args[0])) from None


def default_ledger(scenario: str, seed: int, meth: str, directory: str = "runs") -> Path:
    """runs/<scenario>-s<seed>-<method>.mcap, with -2, -3... when taken (a run never overwrites a ledger)."""
    base = Path(directory) / f"{scenario}-s{seed}-{meth}"
    path, k = base.with_suffix(".mcap"), 1
    while path.exists():
        k += 1
        path = Path(f"{base}-{k}.mcap")
    return path


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_mission(
    scenario: str,
    seed: int,
    method_name: str,
    *,
    peers: str = "inproc",
    mode: str = "lockstep",
    ledger: str | os.PathLike[str] | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    answer_timeout: float = 600.0,
    secure: bool = True,
) -> RunResult:
    """Run one mission and audit it."""
    scn = scenario_or_error(scenario, seed)
    meth = method_or_error(method_name)
    if peers not in ("inproc", "processes"):
        raise UserError(f"--peers must be inproc or processes, not {peers!r}")
    if mode not in ("lockstep", "realtime"):
        raise UserError(f"--mode must be lockstep or realtime, not {mode!r}")
    path = Path(ledger) if ledger is not None else default_ledger(scenario, seed, method_name)
    if path.exists():
        raise UserError(f"{path}: exists; a run never overwrites a ledger (choose another --ledger)")
    path.parent.mkdir(parents=True, exist_ok=True)
    decl = declare(scn, method_name, beta=meth.beta)
    cycle = meth.cycle(seed)
    store = MCAPStore.create(path, batch_schema=ledger_schema())
    processes = 1
    children: list[subprocess.Popen[bytes]] = []
    threads: list[threading.Thread] = []
    bus: Any = None
    security, signer, peer_args = "in-process (no network)", None, []
    peer_log = tempfile.TemporaryFile()  # the children's stderr: a file, never an unread pipe that fills up
    try:
        journal = Journal(store, snapshot_every=1000)
        journal.append([decl], 0)
        if peers == "inproc":
            net = MemoryNetwork()
            bus = net.bus()
            grids, frames = GridCache(size=4), DecodedFrames()
            for r in decl.robots:
                runner = PeerRunner(net.bus(), decl.mission, r.id, grids=grids, frames=frames)
                t = threading.Thread(target=runner.run, name=f"peer-{r.id}", daemon=True)
                threads.append(t)
        else:
            bus, signer, peer_args, security = _zenoh_governor(path, scenario, seed, method_name, secure)
        service = GovernorService(bus, journal, cycle, mode=mode, on_progress=on_progress,
                                  answer_timeout=answer_timeout, signer=signer)
        service.start()
        if peers == "inproc":
            for t in threads:
                t.start()
        else:
            for r in decl.robots:
                children.append(subprocess.Popen(
                    [sys.executable, "-m", "forestboard", "peer", "--robot", r.id, "--mission", decl.mission,
                     *peer_args], stdout=subprocess.DEVNULL, stderr=peer_log))
            processes += len(children)
        service.run()
        for t in threads:
            t.join(timeout=30)
        for c in children:
            try:
                c.wait(timeout=30)
            except subprocess.TimeoutExpired:
                c.kill()
        service.close()
        stats = dict(vars(cycle.stats))
        final = journal.state
        head = store.head()
    finally:
        for c in children:
            if c.poll() is None:
                c.kill()
                c.wait(timeout=10)
        peer_log.close()
        if bus is not None:
            bus.close()
        store.close()
    Path(f"{path}.run.json").write_text(json.dumps({"decision_time_s": stats["t_decide"], "stats": stats,
                                                    "peers": peers, "mode": mode, "processes": processes,
                                                    "security": security}))
    with MCAPStore.open(path, "r") as reread:
        metrics = audit_ledger(reread, scn, decision_time_s=stats["t_decide"])
    return RunResult(scenario=scenario, seed=seed, method=method_name, peers=peers, mode=mode, ledger=str(path),
                     events=head.count, version=final.version, head_hash=head.hash, state_digest=state_digest(final),
                     processes=processes, metrics=metrics, stats=stats, security=security)


def keys_dir_for(ledger: Path) -> Path:
    """Where a secure processes run keeps its keys: `<ledger stem>.keys/` next to the ledger."""
    return ledger.with_suffix(".keys")


def _zenoh_governor(path: Path, scenario: str, seed: int, method_name: str,
                    secure: bool) -> tuple[Any, Any, list[str], str]:
    """The governor's listening bus, its signer (or None), the robot processes' bus arguments, and what the
    run's security is, in words."""
    from peers.bus_zenoh import ZenohBus, zenoh_config

    port = free_port()
    if not secure:
        endpoint = f"tcp/127.0.0.1:{port}"
        return (ZenohBus(zenoh_config(mode="peer", listen=[endpoint])), None, ["--connect", endpoint],
                "INSECURE: plain TCP on loopback, no access control, unsigned ledger (--insecure)")
    from forestboard.cmd_keys import keyed_bus_or_error, participants, signer_or_error, write_keys
    from peers.bus_acl import DEFAULT_HOSTS
    from peers.convert import mission_id

    keys = keys_dir_for(path)
    if keys.exists():
        raise UserError(f"{keys}: exists; a run makes its own keys (remove it or choose another --ledger)")
    endpoint = f"tls/127.0.0.1:{port}"
    write_keys(keys, {"version": 1, "scenario": scenario, "seed": seed, "method": method_name,
                      "mission": mission_id(scenario, seed, method_name),
                      "participants": participants(scenario, seed, []), "sources": [],
                      "hosts": list(DEFAULT_HOSTS), "endpoint": endpoint})
    bus = keyed_bus_or_error(str(keys), "governor", mode="peer", listen=[endpoint], connect=[])
    return (bus, signer_or_error(str(keys)), ["--connect", endpoint, "--keys", str(keys)],
            f"mutual TLS, access control, signed ledger (keys in {keys})")
