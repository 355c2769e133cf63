"""`forestboard run` (the main job), and the parts to run by hand or on several machines: `governor`, `peer`,
`router`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from forestboard.errors import UserError
from forestboard.methods import METHODS
from governor.service import Progress
from sim2d import NAMES

# Liveliness lease of a robot peer's session: a killed peer's token vanishes at once (its socket closes); a frozen
# one after ~0.95 x lease. 5 s keeps a peer starved by a loaded machine from looking dead.
PEER_LEASE_MS = 5000
DEFAULT_EP = "tcp/127.0.0.1:7447"
CONNECT_WAIT_S = 30.0  # how long a peer (or a --connect governor) keeps trying to reach its endpoint

if TYPE_CHECKING:
    from forestboard.methods import Method
    from governor.journal import Journal
    from ledger import MCAPStore
    from sim2d.scenario import Scenario


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    _register_run(sub)
    _register_peer(sub)
    _register_governor(sub)
    ro = sub.add_parser("router", help="run a Zenoh router for multi-host missions",
                        description="Run a Zenoh router listening on EP; governor and peers connect to it as clients. "
                                    "With --keys DIR: mutual TLS and the mission's access control (default deny).")
    ro.add_argument("--listen", default=None, metavar="EP",
                    help="listen endpoint (default tcp/0.0.0.0:7447, or the one in DIR/router.json5 with --keys)")
    ro.add_argument("--keys", metavar="DIR", help="key directory made by `forestboard keys`")
    ro.set_defaults(handler=_router)


def _register_run(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = sub.add_parser(
        "run",
        help="run a mission: the governor plus one robot peer per robot, then audit the ledger",
        description=(
            "Run SCENARIO with METHOD: the governor and one robot peer per robot (separate OS processes talking "
            "over Zenoh on loopback by default, or threads over an in-memory bus with --peers inproc), lockstep "
            "epochs by default. Processes are secure by default: keys are made next to the ledger "
            "(<ledger>.keys/), links are mutual TLS under access control and the ledger is signed; --insecure "
            "keeps plain TCP without signatures. --peers inproc has no network and needs no keys. The ledger is "
            "written under runs/ (never overwritten); the independent auditor then checks every commitment "
            "against the scenario's truth. Progress goes to stderr; the summary (or one JSON object with --json) "
            "to stdout."
        ),
    )
    r.add_argument("scenario", nargs="?", default="factory", metavar="SCENARIO", help=f"one of {', '.join(NAMES)} (default factory)")
    r.add_argument("--seed", type=int, default=42, help="scenario seed, a non-negative integer (default 42)")
    r.add_argument("--method", default="ours", help=f"one of {', '.join(sorted(METHODS))} (default ours)")
    r.add_argument("--peers", choices=("processes", "inproc"), default="processes",
                   help="robot peers as OS processes over Zenoh (default) or threads over an in-memory bus (no "
                        "network, no keys needed)")
    r.add_argument("--insecure", action="store_true",
                   help="processes over plain loopback TCP: no keys, no TLS, no access control, no signatures")
    r.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: each epoch waits for every live robot (deterministic ledger); realtime: takes "
                        "what has arrived")
    r.add_argument("--ledger", metavar="PATH", help="ledger file to write (default runs/<scenario>-s<seed>-<method>.mcap)")
    r.add_argument("--json", action="store_true", help="print one JSON object at the end")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(handler=_run)


def _register_peer(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "peer",
        help="run one robot peer (joins a governor over Zenoh)",
        description=(
            "Run robot ROBOT as a peer: it connects to the governor (or a router) at EP, learns its mission from "
            "the ledger (catching up through the governor's range queryable), simulates its own body, executes "
            "its committed trace, reports and bids each epoch, and exits 0 when the mission ends. With --keys "
            "DIR: client mode over mutual TLS as ROBOT, and only envelopes the governor signed are applied."
        ),
    )
    p.add_argument("--robot", required=True, metavar="ID", help="robot id, e.g. r01")
    p.add_argument("--connect", default=None, metavar="EP",
                   help="Zenoh endpoint (default tcp/127.0.0.1:7447, or the one in DIR/ID.json5 with --keys)")
    p.add_argument("--mission", metavar="M", help="mission id (default: from DIR's manifest with --keys, else the "
                                                  "one mission whose governor answers)")
    p.add_argument("--client", action="store_true", help="connect in client mode (through a router; always with --keys)")
    p.add_argument("--keys", metavar="DIR", help="key directory made by `forestboard keys`")
    p.add_argument("--timeout", type=float, default=None, help="give up after this many seconds")
    p.set_defaults(handler=_peer)


def _register_governor(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    g = sub.add_parser(
        "governor",
        help="run the governor service alone (peers join with `forestboard peer`)",
        description=(
            "Run the governor for SCENARIO/--seed/--method, writing LEDGER, listening on EP (or connecting to a "
            "router). With --resume, rebuild the state from an existing LEDGER and continue where it stopped; "
            "peers re-sync from the range queryable. With --keys DIR: mutual TLS, the access-control rules on "
            "its own session too, and every publication signed with DIR's signing key; by default it then "
            "connects to the router of DIR/governor.json5 (--listen EP to be the one that listens instead)."
        ),
    )
    g.add_argument("scenario", metavar="SCENARIO", help=f"one of {', '.join(NAMES)}")
    g.add_argument("--seed", type=int, default=42)
    g.add_argument("--method", default="ours")
    g.add_argument("--ledger", required=True, metavar="PATH")
    g.add_argument("--listen", metavar="EP", help="listen endpoint (default tcp/127.0.0.1:7447)")
    g.add_argument("--connect", metavar="EP", help="connect to a router instead of listening")
    g.add_argument("--keys", metavar="DIR", help="key directory made by `forestboard keys`")
    g.add_argument("--resume", action="store_true", help="continue an existing ledger")
    g.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    g.add_argument("--join-timeout", type=float, default=120.0, metavar="S",
                   help="wait at most S seconds for every robot to announce itself (default 120)")
    g.add_argument("--grace", type=float, default=2.0, metavar="S",
                   help="a robot whose liveliness token is gone for S seconds is lost (default 2)")
    g.add_argument("--sources", default="", metavar="A,B,...", help="declare proposal sources lockstep waits for")
    g.add_argument("--quiet", action="store_true")
    g.set_defaults(handler=_governor)


def _progress_printer(quiet: bool) -> object:
    last = [0.0]

    def show(p: Progress) -> None:
        now = time.monotonic()
        if quiet or now - last[0] < 0.5:
            return
        last[0] = now
        lost = f"  lost {','.join(p.lost)}" if p.lost else ""
        print(f"epoch {p.epoch:5d}  completed {p.completed:4d}/{p.executable:<4d}  commits {p.commits:5d}  "
              f"rejections {p.rejections:5d}{lost}", file=sys.stderr, flush=True)

    return show


def _run(args: argparse.Namespace) -> int:
    from forestboard.session import run_mission

    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {args.seed}")
    t0 = time.monotonic()
    if args.insecure and args.peers == "processes":
        print("forestboard run: --insecure: plain TCP on loopback, no TLS, no access control, unsigned ledger",
              file=sys.stderr)
    result = run_mission(args.scenario, args.seed, args.method, peers=args.peers, mode=args.mode,
                         ledger=args.ledger, on_progress=_progress_printer(args.quiet),  # type: ignore[arg-type]
                         secure=not args.insecure)
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    m = summary["metrics"]
    rows = [
        ("scenario", f"{result.scenario} (seed {result.seed})"), ("method", result.method),
        ("peers", f"{result.peers}, {result.processes} OS process(es), {result.mode}"),
        ("security", result.security), ("ledger", result.ledger),
        ("events", result.events), ("head hash", result.head_hash), ("state digest", result.state_digest),
        ("raw completion", f"{m['raw_completion']:.3f}"), ("safe completion", f"{m['safe_completion']:.3f}"),
        ("invalid", m["invalid"]), ("lock violations", m["lock_violations"]), ("duplicates", m["duplicates"]),
        ("abandoned", m["abandoned"]), ("disruption events", m["disruption_events"]), ("epochs", m["epochs"]),
        ("candidate evals", m["candidate_evals"]), ("decision time", f"{m['decision_time_s']:.3f} s"),
        ("wall time", f"{time.monotonic() - t0:.1f} s"),
    ]
    for k, v in rows:
        print(f"{k:<18} {v}")
    return 0


def join_bus(pid: str, *, keys: str | None, connect: str | None, client: bool, timeout: float | None,
             mission: str | None) -> tuple[Any, str | None, str, Any]:
    """A robot's or a source's way onto the bus: (bus, mission id or None, the range key to discover it on, the
    governor's seal verifier or None). With a key directory: mutual TLS as `pid`, client mode, the mission from
    the manifest, seals checked. Without: plain TCP. Every failure is one line (UserError)."""
    wait = CONNECT_WAIT_S if timeout is None else min(timeout, CONNECT_WAIT_S)
    if keys:  # the governor or router may not be listening yet: keep trying for a while
        from forestboard.cmd_keys import keyed_bus_or_error, mission_or_discovery, read_manifest, verifier_or_error

        named, expr = mission_or_discovery(read_manifest(keys))
        verifier = verifier_or_error(keys)
        bus = keyed_bus_or_error(keys, pid, mode="client", lease_ms=PEER_LEASE_MS, wait=wait,
                                 connect=[connect] if connect else None)
        return bus, mission or named, expr, verifier
    from peers.bus_zenoh import BusUnavailable, ZenohBus, zenoh_config

    conf = zenoh_config(mode="client" if client else "peer", connect=[connect or DEFAULT_EP], lease_ms=PEER_LEASE_MS)
    try:
        return ZenohBus(conf, wait=wait), mission, "fb/*/ledger/range", None
    except BusUnavailable as err:
        raise UserError(str(err)) from None


def _peer(args: argparse.Namespace) -> int:
    from peers.errors import PeerError
    from peers.runner import PeerRunner, discover_mission

    bus, mission, expr, verifier = join_bus(args.robot, keys=args.keys, connect=args.connect, client=args.client,
                                            timeout=args.timeout, mission=args.mission)
    try:
        mission = mission or discover_mission(bus, key_expr=expr)
        return PeerRunner(bus, mission, args.robot, verifier=verifier,
                          log=lambda m: print(f"peer {args.robot}: {m}", file=sys.stderr)).run(args.timeout)
    except PeerError as err:
        raise UserError(str(err)) from None
    finally:
        bus.close()


def _governor_bus(args: argparse.Namespace) -> tuple[Any, Any]:
    """The governor's bus (and its signer with --keys). The bus first: a taken port fails before any ledger is
    written; a ledger on disk means we are listening."""
    if args.keys:
        from forestboard.cmd_keys import check_mission, keyed_bus_or_error, read_manifest, signer_or_error

        check_mission(read_manifest(args.keys), args.scenario, args.seed, args.method)
        signer = signer_or_error(args.keys)
        if args.listen:
            return keyed_bus_or_error(args.keys, "governor", mode="peer", listen=[args.listen], connect=[]), signer
        return keyed_bus_or_error(args.keys, "governor", mode="client", wait=CONNECT_WAIT_S,
                                  connect=[args.connect] if args.connect else None), signer
    from peers.bus_zenoh import BusUnavailable, ZenohBus, zenoh_config

    conf = zenoh_config(mode="client", connect=[args.connect]) if args.connect else zenoh_config(
        mode="peer", listen=[args.listen or DEFAULT_EP])
    try:
        return ZenohBus(conf, wait=CONNECT_WAIT_S if args.connect else 0.0), None
    except BusUnavailable as err:
        raise UserError(str(err)) from None


def _governor(args: argparse.Namespace) -> int:
    from forestboard.session import method_or_error, scenario_or_error
    from governor.service import GovernorService

    if args.join_timeout < 0 or args.grace < 0:
        raise UserError("--join-timeout and --grace must be non-negative")
    if args.listen and args.connect:
        raise UserError("--listen and --connect exclude each other")
    path = Path(args.ledger)
    if path.exists() and not args.resume:
        raise UserError(f"{path}: exists; use --resume to continue it")
    # The bus before the scenario is generated (the slow part of start-up): a restarted governor is listening
    # again at once, and its waiting robots reconnect while it rebuilds; they ask for the range until it serves.
    bus, signer = _governor_bus(args)
    try:
        scn = scenario_or_error(args.scenario, args.seed)
        meth = method_or_error(args.method)
        journal, store = _open_journal(args, path, scn, meth)
    except BaseException:
        bus.close()
        raise
    cycle = meth.cycle(args.seed)
    service = GovernorService(bus, journal, cycle, mode=args.mode, join_timeout=args.join_timeout,
                              grace=args.grace, signer=signer,
                              on_progress=_progress_printer(args.quiet))  # type: ignore[arg-type]
    try:
        service.start()
        service.run()
    finally:
        service.close()
        bus.close()
        store.close()
    print(json.dumps({"ledger": str(path), "events": journal.state.version, "head_hash": journal.head}))
    return 0


def _open_journal(args: argparse.Namespace, path: Path, scn: Scenario, meth: Method) -> tuple[Journal, MCAPStore]:
    """The governor's journal: a resumed ledger refolded to its intact head, or a new one holding the declaration."""
    from governor.journal import Journal, ledger_schema
    from ledger import MCAPStore
    from peers.convert import declare
    from replay.rebuild import rebuild

    store = _open_to_resume(path) if args.resume else None
    if store is not None:
        result = rebuild(store)  # the store was cut back to its intact prefix; the state after all of it
        state = result.state
        if not result.valid or state.version != store.head().count:
            store.close()
            raise UserError(f"{path}: cannot resume: {result.reason or 'the ledger does not fold to its head'}")
        m = state.mission
        if m is None or (m.scenario, m.seed, m.method) != (args.scenario, args.seed, args.method):
            store.close()
            raise UserError(f"{path}: the ledger is not a {args.scenario}/seed {args.seed}/{args.method} mission")
        return Journal(store, state, snapshot_every=1000), store
    try:
        decl = declare(scn, args.method, beta=meth.beta, sources=[x for x in args.sources.split(",") if x])
    except ValueError as err:
        raise UserError(f"--sources: {err}") from None
    path.unlink(missing_ok=True)  # with --resume: a ledger that holds no event (a crash before the first)
    path.parent.mkdir(parents=True, exist_ok=True)
    store = MCAPStore.create(path, batch_schema=ledger_schema())
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    return journal, store

def _open_to_resume(path: Path) -> MCAPStore | None:
    """The ledger at `path` opened for appending, recovered to its intact prefix; None when it holds no event at
    all (a governor killed before its first append: there is nothing to continue, and nothing to lose)."""
    from ledger import CorruptLedger, LedgerError, MCAPStore, NotALedger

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


def _router(args: argparse.Namespace) -> int:
    from peers.bus_zenoh import BusUnavailable, run_router

    if args.keys:
        from forestboard.cmd_keys import keyed_bus_or_error, read_manifest

        read_manifest(args.keys)
        bus = keyed_bus_or_error(args.keys, "router", mode="router", listen=[args.listen] if args.listen else None)
        where = args.listen or read_manifest(args.keys).get("endpoint", "its configured endpoint")
    else:
        try:
            bus = run_router([args.listen or "tcp/0.0.0.0:7447"])
        except BusUnavailable as err:
            raise UserError(str(err)) from None
        where = args.listen or "tcp/0.0.0.0:7447"
    mode = "mutual TLS, access control on" if args.keys else "plain TCP, no access control"
    print(f"router listening on {where} ({mode}; Ctrl-C to stop)", file=sys.stderr)
    try:
        while True:
            time.sleep(3600)
    finally:
        bus.close()
