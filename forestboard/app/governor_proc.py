"""`forestboard governor`: the governor service alone, listening (or connected to a router) on Zenoh, writing
its ledger; robots join with `forestboard peer`, declared sources with `forestboard agent`.

Exit codes: 0 when the mission ended, 2 for bad input (one line), 1 when no robot of the mission announced
itself within `--join-timeout` (`NO_ROBOT_EXIT`): the ledger then holds what was written before the wait (a
new one: the declaration alone) and the governor ends instead of running a mission nobody takes part in; start
the robots and continue it with `--resume`."""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import Any

from forestboard.app.joining import CONNECT_WAIT_S, DEFAULT_EP, check_endpoint
from forestboard.app.keydir import check_mission, keyed_bus_or_error, read_manifest, signer_or_error
from forestboard.app.ledgerio import create_ledger, make_folder
from forestboard.app.methods import Method
from forestboard.app.mission import method_or_error, scenario_or_error
from forestboard.app.progress import progress_printer
from forestboard.app.waiting import saying, unchanged
from forestboard.errors import UserError
from forestboard.runtime import collector_paused
from governor import keyspace
from governor.events import MissionDeclared, decode_event, hazards_of, robot_count_of, stress_of
from sim2d import NAMES, SIZED, robot_count
from governor.model import RobotStatus
from governor.service.journal import Journal, ledger_schema
from governor.service.service import GovernorService
from governor.state.state import State
from ledger import CorruptLedger, LedgerError, LedgerExists, MCAPStore, NotALedger
from ledger.trust import Signer
from peers.bus.zenoh import BusUnavailable, ConfigError, ZenohBus, zenoh_config
from peers.convert import declare
from replay.rebuild import rebuild
from sim2d.scenario import Scenario

NO_ROBOT_EXIT = 1


@dataclass(frozen=True)
class GovernorOptions:
    """What `forestboard governor` was asked: the mission (scenario, seed, method, stress, hazard mode,
    declared sources), its ledger, the bus (listen or connect, key directory) and the waits."""

    scenario: str
    seed: int
    method: str
    ledger: str
    listen: str | None = None
    connect: str | None = None
    keys: str | None = None
    resume: bool = False
    stress: float = 0.0
    hazards: str = "declared"
    robots: int | None = None  # the robot count of a sized scenario (None: its default)
    mode: str = "lockstep"
    join_timeout: float = 120.0
    grace: float = 2.0
    sources: str = ""
    quiet: bool = False


def run_governor(args: GovernorOptions) -> int:
    """Run the governor service for `args` until the mission ends; the exit code."""
    if args.join_timeout < 0 or args.grace < 0:
        raise UserError("--join-timeout and --grace must be non-negative")
    if args.listen and args.connect:
        raise UserError("--listen and --connect exclude each other")
    check_endpoint(args.listen, "--listen")
    check_endpoint(args.connect, "--connect")
    path = Path(args.ledger)
    if path.exists() and not args.resume:
        raise UserError(f"{path}: exists; use --resume to continue it")
    if not args.resume and not path.parent.is_dir():
        raise UserError(f"{path.parent}: no such folder for --ledger (create it first)")
    # The bus before the scenario is generated (the slow part of start-up): a restarted governor is listening
    # again at once, and its waiting robots reconnect while it rebuilds; they ask for the range until it serves.
    with saying(_router_note(args)):
        bus, signer = _governor_bus(args)
    try:
        scn = scenario_or_error(args.scenario, args.seed, args.stress, args.robots)
        meth = method_or_error(args.method)
        journal, store = _open_journal(args, path, scn, meth)
    except BaseException:
        bus.close()
        raise
    cycle = meth.cycle(args.seed)
    progress = progress_printer(args.quiet)
    service = GovernorService(bus, journal, cycle, mode=args.mode, join_timeout=args.join_timeout,
                              grace=args.grace, signer=signer, on_progress=progress, deciding=collector_paused)
    try:
        service.start()
        t0 = time.monotonic()
        mission = journal.declared.mission.mission
        with saying(lambda s: f"forestboard governor: waiting for a robot of mission {mission} to join: {s:.0f} s "
                              f"of {args.join_timeout:g} s (--join-timeout); start one with `forestboard peer`"):
            joined = journal.declared.clock.ended or _a_robot_joins(bus, journal, args.join_timeout)
        if not joined:
            print(f"forestboard governor: no robot of mission {journal.declared.mission.mission} joined within "
                  f"{args.join_timeout:g} s (--join-timeout); {path} holds {journal.state.version} event(s), "
                  f"continue it with --resume", file=sys.stderr)
            return NO_ROBOT_EXIT
        service.join_timeout = max(0.0, args.join_timeout - (time.monotonic() - t0))  # the rest of the wait
        with saying(unchanged(lambda: journal.state.version, lambda s: _barrier_note(service, s))):
            service.run()
    finally:
        progress.close()
        service.close()
        bus.close()
        store.close()
    print(json.dumps({"ledger": str(path), "events": journal.state.version, "head_hash": journal.head}))
    return 0


def _router_note(args: GovernorOptions) -> Callable[[float], str | None]:
    """What a governor that connects (to a router) says while the router is not there yet."""
    where = args.connect or ("the router in the bundle's config" if args.keys else None)

    def note(s: float) -> str | None:
        if args.listen or where is None:
            return None
        return (f"forestboard governor: waiting for the router at {where}: {s:.0f} s of {CONNECT_WAIT_S:.0f} s "
                f"(start it with `forestboard router`)")

    return note


def _barrier_note(service: GovernorService, s: float) -> str:
    """What a governor whose ledger has not moved says: who it waits for."""
    waiting = service.awaited()
    who = ", ".join(waiting) if waiting else "nobody (deciding)"
    epoch = service.journal.declared.clock.epoch
    return f"forestboard governor: epoch {epoch} has not moved for {s:.0f} s: waiting for {who}"


def _a_robot_joins(bus: Any, journal: Journal, timeout: float) -> bool:
    """Whether a robot of the mission announces itself (its liveliness token) within `timeout` seconds."""
    s = journal.declared
    robots = {rid for rid, r in s.board.robots.items() if r.status is not RobotStatus.LOST}
    joined = threading.Event()

    def seen(key: str, alive: bool) -> None:
        if alive and key.rsplit("/", 1)[-1] in robots:
            joined.set()

    watch = bus.watch_alive(keyspace.alive_expr(s.mission.mission), seen)
    try:
        return joined.wait(timeout)
    finally:
        watch.close()


def _governor_bus(args: GovernorOptions) -> tuple[Any, Signer | None]:
    """The governor's bus (and its signer with --keys). The bus first: a taken port fails before any ledger is
    written; a ledger on disk means we are listening."""
    if args.keys:
        check_mission(read_manifest(args.keys), args.scenario, args.seed, args.method,
                      robot_count(args.scenario, args.robots) if args.scenario in SIZED else None)
        signer = signer_or_error(args.keys)
        if args.listen:
            return keyed_bus_or_error(args.keys, "governor", mode="peer", listen=[args.listen], connect=[]), signer
        return keyed_bus_or_error(args.keys, "governor", mode="client", wait=CONNECT_WAIT_S,
                                  connect=[args.connect] if args.connect else None), signer
    try:
        conf = zenoh_config(mode="client", connect=[args.connect]) if args.connect else zenoh_config(
            mode="peer", listen=[args.listen or DEFAULT_EP])
        return ZenohBus(conf, wait=CONNECT_WAIT_S if args.connect else 0.0), None
    except (BusUnavailable, ConfigError) as err:
        raise UserError(str(err)) from None


def _open_journal(args: GovernorOptions, path: Path, scn: Scenario, meth: Method) -> tuple[Journal, MCAPStore]:
    """The governor's journal: a resumed ledger refolded to its intact head, or a new one holding the
    declaration."""
    store = _open_to_resume(path) if args.resume else None
    if store is not None:
        result = rebuild(store)  # the store was cut back to its intact prefix; the state after all of it
        state = result.state
        if not result.valid or state.version != store.head().count:
            store.close()
            raise UserError(f"{path}: cannot resume: {result.reason or 'the ledger does not fold to its head'}")
        if not isinstance(state, State) or (state.mission.scenario, state.mission.seed, state.mission.method) != (
                args.scenario, args.seed, args.method):
            store.close()
            raise UserError(f"{path}: the ledger is not a {args.scenario}/seed {args.seed}/{args.method} mission")
        _same_declaration(store, path, args)
        return Journal(store, state, snapshot_every=1000), store
    try:
        decl = declare(scn, args.method, beta=meth.beta, sources=[x for x in args.sources.split(",") if x],
                       blackboard=meth.policy.blackboard, hazards=args.hazards)
    except ValueError as err:
        raise UserError(f"--sources: {err}") from None
    try:
        if path.exists():  # with --resume: a ledger that holds no event (a crash before the first)
            path.unlink()
    except OSError as err:
        raise UserError(f"{path}: cannot replace the empty ledger ({err.strerror or err})") from None
    make_folder(path.parent)
    try:
        store = create_ledger(path, ledger_schema())
    except LedgerExists:
        raise UserError(f"{path}: exists; use --resume to continue it") from None
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    return journal, store


def _same_declaration(store: MCAPStore, path: Path, args: GovernorOptions) -> None:
    """A resumed ledger was declared at the --stress, --hazards and robot count given (UserError otherwise)."""
    first = next(iter(store.read(0, 1)), None)
    decl = decode_event(first.payload) if first is not None else None
    if isinstance(decl, MissionDeclared) and (stress_of(decl), hazards_of(decl)) != (args.stress, args.hazards):
        store.close()
        raise UserError(f"{path}: the ledger was declared at stress {stress_of(decl):g} with {hazards_of(decl)} "
                        f"hazards, not stress {args.stress:g} with {args.hazards} hazards")
    want = robot_count(args.scenario, args.robots) if args.scenario in NAMES else None
    if isinstance(decl, MissionDeclared) and robot_count_of(decl) != want:
        store.close()
        raise UserError(f"{path}: the ledger was declared with {robot_count_of(decl)} robots, not {want}")


def _open_to_resume(path: Path) -> MCAPStore | None:
    """The ledger at `path` opened for appending, recovered to its intact prefix; None when it holds no event
    at all (a governor killed before its first append: there is nothing to continue, and nothing to lose)."""
    if not path.exists():
        raise UserError(f"{path}: no ledger to resume")
    try:
        store = MCAPStore.open(path, "a")
    except NotALedger as err:
        if path.stat().st_size == 0:
            return None
        raise UserError(f"{path}: not a forestboard ledger ({err.reason})") from None
    except CorruptLedger as err:
        if err.recovery.intact_events == 0:
            return None  # torn inside the file header
        raise UserError(str(err)) from None
    except LedgerError as err:
        raise UserError(str(err)) from None
    if store.head().count == 0:
        store.close()
        return None
    return store
