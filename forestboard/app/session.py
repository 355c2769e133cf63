"""Running one mission end to end: the composition root wires scenario → declaration → ledger → governor
service → robot peers (threads over the in-memory bus, or OS processes over Zenoh) → independent audit.

The ledger is written through the journal to an MCAP file (snapshots every 1,000 events); decision wall-clock
time and proposal time, which never enter the ledger, go to a sidecar `<ledger>.run.json` that
`forestboard audit --metrics` reads, with the decision time of every epoch (`epoch_decision_s`, in epoch order;
bench/bench_scale.py takes its p50 and p99 from it).

Two times, so that methods compare like for like. Decision time (`decision_time_s`, the cycle's `t_decide`) is
the governor's own work; proposal time (`proposal_time_s`) is the time spent generating proposals, one total per
mission: the sources the cycle calls in-process (a baseline's allocator, the noisy agent, the repairer or global
replanner; the cycle's `t_propose`, governor wall-clock, excluded from the decision time), plus, for methods that
use robots' bids, each robot's bid planning (CPU time of its thread, peers.robot.robot `t_bids`, summed over robots and
epochs), plus an in-process agent's answers (wall-clock). A baseline's robots still answer with bids, which its
cycle drops, so their planning is not its proposal time. With `peers="processes"` each robot process writes its
bid-planning time to a file of its own when the mission ends (`forestboard peer --timing-out`, a temporary folder
of the run; never the ledger), and so does an agent process (`forestboard agent --timing-out`); the run sums
them, and a child that left no file (killed, crashed) makes `proposal_time_s` None. In-process peers share one cost-grid cache (robots holding the same belief plan on the same grid; see
sim2d.planner) and the decoding of the ledger frames they are all handed (each still checks the chain itself;
see peers.replica). Processes mode starts the governor in this process, listening on a free loopback port, and the
robots as `forestboard peer` processes: fleets of `fleet_size` robots per process (`peer --robots`; by default
one fleet per core, forestboard.app.fleets), or one process per robot with `fleet_size=1`; every child is ended
by its pid when the run ends or fails.

Processes are secure by default: the run makes a key directory next to its ledger (`<ledger stem>.keys/`, see
`forestboard keys`), the governor listens over mutual TLS with the access-control rules on its own session (it
is the one the robots connect to, in client mode) and signs every publication; each peer process gets its own
bundle (`--keys <ledger stem>.keys/<id>`: a fleet's, whose certificate writes for exactly its robots, or a lone
robot's), so it holds only its own identity and applies only signed envelopes.
When the run ends, however it ends, every private key it made is removed: what stays beside the ledger is
`ca.pem`, the governor's public key and the manifest, enough for `replay --keys`. `secure=False` (`--insecure`)
keeps plain loopback TCP without keys or signatures.

With an agent (`AgentSpec`, `run --agent`), the mission declares its source id, so lockstep waits for its answer
every epoch: in-process it is an `AgentClient` thread over the memory bus; with processes, the run's keys hold
the source as a participant and a `forestboard agent` child joins with them (or over plain TCP with
`secure=False`), ended by its pid like the robots."""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forestboard.app.agents import AgentSpec
from forestboard.app.keydir import (
    MANIFEST_VERSION,
    keyed_bus_or_error,
    participants,
    signer_or_error,
    write_keys,
)
from forestboard.app.launch import Launch
from forestboard.app.ledgerio import create_ledger, make_folder
from forestboard.app.methods import Method
from forestboard.app.mission import method_or_error, scenario_or_error
from forestboard.errors import UserError
from forestboard.runtime import collector_paused
from governor.events import HAZARD_MODES, MissionDeclared, hazards_of
from governor.keyspace import valid_id
from governor.service.journal import Journal, ledger_schema
from governor.service.progress import Progress
from governor.service.service import GovernorService
from governor.state.state import state_digest
from ledger import LedgerExists, MCAPStore
from peers.bus.acl import DEFAULT_HOSTS
from peers.convert import declare, mission_id
from replay.auditor.auditor import audit_ledger
from replay.auditor.metrics import Metrics
from sim2d import SIZED, Scenario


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
    proposal_time_s: float | None = None  # seconds generating proposals (see Launch.proposal_time); None: unknown
    stress: float = 0.0
    hazards: str = "declared"
    fleet_size: int | None = None  # robots per peer process (processes runs); None in-process
    robots: int | None = None  # the robot count of a sized scenario (None: a scenario of fixed size)

    def summary(self) -> dict[str, Any]:
        m = self.metrics
        return {
            "scenario": self.scenario, "seed": self.seed, "stress": self.stress, "hazards": self.hazards,
            **({"robots": self.robots} if self.robots is not None else {}),
            "method": self.method, "peers": self.peers,
            "mode": self.mode, "ledger": self.ledger, "events": self.events, "version": self.version,
            "head_hash": self.head_hash, "state_digest": self.state_digest, "processes": self.processes,
            "security": self.security, "fleet_size": self.fleet_size,
            "metrics": {
                "raw_completion": m.raw_completion, "safe_completion": m.safe_completion, "invalid": m.invalid,
                "invalid_knowable": m.invalid_knowable, "invalid_unforeseeable": m.invalid_unforeseeable,
                "lock_violations": m.lock_violations, "duplicates": m.duplicates, "abandoned": m.abandoned,
                "disruption_events": m.disruption_events, "decision_time_s": m.decision_time_s,
                "proposal_time_s": self.proposal_time_s,
                "epochs": m.epochs, "candidate_evals": m.candidate_evals,
                "executable_nodes": m.executable_nodes, "completed": m.completed,
                "disturbances": m.disturbances, "failed_checks": sum(m.rejections.values()),
                "commits": m.commits, "inputs_rejected": m.inputs_rejected,
            },
        }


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


def _declaration(scn: Scenario, meth: Method, agent: AgentSpec | None, hazards: str) -> MissionDeclared:
    """The mission declaration `meth` runs `scn` under (with the agent as a declared source)."""
    return declare(scn, meth.name, beta=meth.beta, sources=(agent.source,) if agent else (),
                   blackboard=meth.policy.blackboard, hazards=hazards)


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
    agent: AgentSpec | None = None,
    foxglove: int | None = None,
    on_live: Callable[[int], None] | None = None,
    stress: float = 0.0,
    hazards: str = "declared",
    fleet_size: int | None = None,
    robots: int | None = None,
) -> RunResult:
    """Run one mission (with `agent` as a declared proposal source when given) and audit it. With `foxglove`
    (a port, 0 for a free one), the mission is streamed live to the Foxglove app; `on_live` is told the port.
    `stress` in [0, 1], `hazards` ("declared" or "sensed", see peers.convert.declare) and `robots` (a sized
    scenario's robot count) are declared; `fleet_size` robots share a peer process (processes only; None: one
    process per core, see Launch.plan)."""
    scn, meth, path = _checked(scenario, seed, method_name, peers, mode, ledger, agent, stress, hazards, fleet_size,
                               robots)
    port_or_error(foxglove)  # a taken port fails before any ledger is written
    return drive_mission(scn, _declaration(scn, meth, agent, hazards), meth.cycle(seed), meth.policy.robot_bids, path,
                         peers=peers, mode=mode, on_progress=on_progress, answer_timeout=answer_timeout,
                         secure=secure, agent=agent, foxglove=foxglove, on_live=on_live, fleet_size=fleet_size,
                         default=(scenario, seed, method_name) if ledger is None else None)


def drive_mission(scn: Scenario, decl: MissionDeclared, cycle: Any, robot_bids: bool, path: Path, *,
                  peers: str = "inproc", mode: str = "lockstep", on_progress: Callable[[Progress], None] | None = None,
                  answer_timeout: float = 600.0, secure: bool = True, agent: AgentSpec | None = None,
                  backend: Any = None, foxglove: int | None = None, on_live: Callable[[int], None] | None = None,
                  method: str | None = None, store_hook: Callable[[MCAPStore], None] | None = None,
                  fleet_size: int | None = None, default: tuple[str, int, str] | None = None) -> RunResult:
    """Run the mission `decl` declares (of scenario `scn`) with `cycle` deciding, into a new ledger at `path`
    (checked), and audit it: what `run_mission` and a fork (forestboard.app.fork) share. `backend` replaces the
    in-process agent's own; `method` names the method the result reports (default the declared one); `store_hook`
    is handed the new ledger's store before anything is written; `fleet_size` as for `run_mission`; `default`
    names the run when `path` is the default one (a name another run took meanwhile moves on, see _new_ledger)."""
    launch = Launch(peers, agent, fleet_size, [r.id for r in decl.robots], backend)  # a bad grouping: no file made
    try:
        store, path = _new_ledger(path, default)
    except BaseException:
        launch.close()  # nothing started yet: its temporary files go
        raise
    if store_hook is not None:
        store_hook(store)
    live = None
    try:
        journal = Journal(store, snapshot_every=1000)
        journal.append([decl], 0)
        if foxglove is not None:
            live = _live(store, foxglove, on_live, path)
            on_progress = _feeding(live, on_progress)
        if peers == "inproc":
            bus, signer = launch.threads_over_memory(decl)
        else:
            bus, signer = _zenoh_governor(launch, path, scn, decl.method, secure, agent)
        launch.bus = bus
        service = GovernorService(bus, journal, cycle, mode=mode, on_progress=on_progress,
                                  answer_timeout=answer_timeout, signer=signer, deciding=collector_paused)
        service.start()
        launch.start(decl)
        service.run()
        launch.wait()
        service.close()
        stats = dict(vars(cycle.stats))  # the per-epoch decision times go to the sidecar alone (_sidecar)
        proposal_time = launch.proposal_time(stats["t_propose"], robot_bids)
        final, head = journal.state, store.head()
    finally:
        launch.close()
        if live is not None:
            live.close()
        store.close()
    _sidecar(path, stats, peers, mode, launch, proposal_time)
    with MCAPStore.open(path, "r") as reread:
        metrics = audit_ledger(reread, scn, decision_time_s=stats["t_decide"])
    return RunResult(scenario=decl.scenario, seed=decl.seed, method=method or decl.method, peers=peers, mode=mode,
                     ledger=str(path), events=head.count, version=final.version, head_hash=head.hash,
                     state_digest=state_digest(final), processes=launch.processes, metrics=metrics, stats=stats,
                     security=launch.security, proposal_time_s=proposal_time, stress=float(scn.stress),
                     hazards=hazards_of(decl), fleet_size=launch.fleet_size, robots=_robots(scn))


def _sidecar(path: Path, stats: dict[str, Any], peers: str, mode: str, launch: Launch,
             proposal_time: float | None) -> None:
    """`<ledger>.run.json`: what never enters the ledger (decision and proposal wall-clock, how the peers ran),
    with the decision time of every epoch in epoch order (`epoch_decision_s`, microsecond resolution; taken out
    of `stats`, which a grid row copies)."""
    per_epoch = stats.pop("epoch_decide")
    Path(f"{path}.run.json").write_text(json.dumps({"decision_time_s": stats["t_decide"],
                                                    "epoch_decision_s": [round(t, 6) for t in per_epoch],
                                                    "proposal_time_s": proposal_time, "stats": stats,
                                                    "peers": peers, "mode": mode, "processes": launch.processes,
                                                    "fleet_size": launch.fleet_size,
                                                    "security": launch.security}))


def _robots(scn: Scenario) -> int | None:
    """The robot count of a sized scenario (None for one of fixed size)."""
    return len(scn.robots) if scn.name in SIZED else None


def _new_ledger(path: Path, default: tuple[str, int, str] | None) -> tuple[MCAPStore, Path]:
    """The run's new ledger file, made atomically. On the default path (`default` names the run) a name another
    run took meanwhile moves on to the next free one (-2, -3, ...); a --ledger path taken is one line."""
    for _ in range(1000):
        try:
            return create_ledger(path, ledger_schema()), path
        except LedgerExists:
            if default is None:
                raise UserError(f"{path}: exists; a run never overwrites a ledger (choose another --ledger)") from None
            path = default_ledger(*default, directory=str(path.parent))
    raise UserError(f"{path.parent}: no free default ledger name; choose one with --ledger")


def port_or_error(port: int | None, host: str = "127.0.0.1") -> None:
    """UserError (exit 2) when `port` on `host` is taken by another listener (None or 0: nothing to check)."""
    if not port:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT is free to a server
        try:
            s.bind((host, port))
        except OSError as err:
            raise UserError(f"--foxglove {port}: the port is taken ({err.strerror or err}); choose another, or 0 "
                            f"for a free one") from None


def _live(store: MCAPStore, port: int, on_live: Callable[[int], None] | None, path: Path) -> Any:
    from forestboard.view.live import LiveStream  # the Foxglove server, loaded only for a live run

    try:
        live = LiveStream(store, port)
    except RuntimeError as err:  # the server could not bind its port (taken since the check): no ledger is left
        store.close()
        path.unlink(missing_ok=True)
        raise UserError(f"--foxglove {port}: {err}") from None
    if on_live is not None:
        on_live(live.port)
    return live


def _feeding(live: Any, then: Callable[[Progress], None] | None) -> Callable[[Progress], None]:
    """The progress hook that first hands the live stream what the epoch appended."""
    def hook(p: Progress) -> None:
        live.feed()
        if then is not None:
            then(p)

    return hook


def _checked(scenario: str, seed: int, method_name: str, peers: str, mode: str,
             ledger: str | os.PathLike[str] | None, agent: AgentSpec | None,
             stress: float = 0.0, hazards: str = "declared",
             fleet_size: int | None = None, robots: int | None = None) -> tuple[Scenario, Method, Path]:
    """The scenario, the method and the ledger path of a run, every argument checked (UserError) before any
    file is made."""
    if fleet_size is not None and (fleet_size < 1 or peers != "processes"):
        raise UserError(f"--fleet-size must be at least 1, not {fleet_size}" if fleet_size < 1
                        else "--fleet-size is for --peers processes (in-process robots are threads of one process)")
    if hazards not in HAZARD_MODES:
        raise UserError(f"--hazards must be one of {', '.join(HAZARD_MODES)}, not {hazards!r}")
    scn = scenario_or_error(scenario, seed, stress, robots)
    meth = method_or_error(method_name)
    if peers not in ("inproc", "processes"):
        raise UserError(f"--peers must be inproc or processes, not {peers!r}")
    if mode not in ("lockstep", "realtime"):
        raise UserError(f"--mode must be lockstep or realtime, not {mode!r}")
    if agent is not None:
        if not valid_id(agent.source):
            raise UserError(f"--agent-source {agent.source!r} is not a valid id (1-64 letters, digits, '_' or '-')")
        if agent.source in {r.id for r in scn.robots} | {"governor", "router"}:
            raise UserError(f"--agent-source {agent.source!r} is already a participant of the mission")
        agent.backend_object()  # a bad combination (openai without a URL) fails before any file is made
    path = Path(ledger) if ledger is not None else default_ledger(scenario, seed, method_name)
    if path.exists():
        raise UserError(f"{path}: exists; a run never overwrites a ledger (choose another --ledger)")
    if ledger is None:
        make_folder(path.parent)  # the default runs/ folder is made; no other
    elif not path.parent.is_dir():
        raise UserError(f"{path.parent}: no such folder for --ledger (create it first)")
    return scn, meth, path


def keys_dir_for(ledger: Path) -> Path:
    """Where a secure processes run keeps its keys: `<ledger stem>.keys/` next to the ledger."""
    return ledger.with_suffix(".keys")


def _zenoh_governor(launch: Launch, path: Path, scn: Scenario, method_name: str, secure: bool,
                    agent: AgentSpec | None = None) -> tuple[Any, Any]:
    """The governor's listening bus and its signer (or None); tells `launch` the robot processes' bus arguments,
    the run's key directory (whose private keys `launch.close` removes) and what the run's security is."""
    from peers.bus.zenoh import ZenohBus, zenoh_config  # Zenoh, loaded only for a processes run

    port = free_port()
    if not secure:
        endpoint = f"tcp/127.0.0.1:{port}"
        launch.child_args = ["--connect", endpoint, "--insecure"]
        launch.security = "INSECURE: plain TCP on loopback, no access control, unsigned ledger (--insecure)"
        return ZenohBus(zenoh_config(mode="peer", listen=[endpoint])), None
    keys = keys_dir_for(path)
    sources = [agent.source] if agent is not None else []
    if keys.exists():
        raise UserError(f"{keys}: exists; a run makes its own keys (remove it or choose another --ledger)")
    endpoint = f"tls/127.0.0.1:{port}"
    launch.keys = keys
    scenario, seed, robots = scn.name, scn.seed, _robots(scn)
    write_keys(keys, {"version": MANIFEST_VERSION, "scenario": scenario, "seed": seed, "method": method_name,
                      "mission": mission_id(scenario, seed, method_name),
                      "participants": participants(scenario, seed, sources, launch.fleets, robots),
                      "fleets": launch.fleets, "sources": sources,
                      "hosts": list(DEFAULT_HOSTS), "endpoint": endpoint})
    launch.child_args = ["--connect", endpoint]
    launch.security = f"mutual TLS, access control, signed ledger (public keys kept in {keys})"
    governor = str(keys / "governor")
    return (keyed_bus_or_error(governor, "governor", mode="peer", listen=[endpoint], connect=[]),
            signer_or_error(governor))
