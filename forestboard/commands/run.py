"""`forestboard run` (the main job), and the parts to run by hand or on several machines: `governor`, `peer`,
`router`."""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path
from typing import Any

from forestboard.errors import UserError
from forestboard.app.methods import METHODS
from governor.events import HAZARD_MODES
from governor.service.service import Progress
from sim2d import NAMES

# Liveliness lease of a robot peer's session: a killed peer's token vanishes at once (its socket closes); a frozen
# one after ~0.95 x lease. 5 s keeps a peer starved by a loaded machine from looking dead.
PEER_LEASE_MS = 5000
DEFAULT_EP = "tcp/127.0.0.1:7447"
CONNECT_WAIT_S = 30.0  # how long a peer (or a --connect governor) keeps trying to reach its endpoint

_ENDPOINT = re.compile(r"(tcp|tls)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):([0-9]{1,5})")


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
    _register_mission_flags(r)
    r.add_argument("--json", action="store_true", help="print one JSON object at the end")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--foxglove", nargs="?", const=8765, type=_port, metavar="PORT",
                   help="stream the mission live to the Foxglove app at ws://127.0.0.1:PORT while it runs "
                        "(default port 8765; 0 picks a free one); `forestboard view` plays a finished ledger")
    _register_agent_flags(r)
    r.set_defaults(handler=_run)


def mission_flags(args: argparse.Namespace) -> tuple[float, str]:
    """--stress and --hazards checked: (a number in [0, 1], a hazard mode); UserError (one line) otherwise."""
    try:
        stress = float(args.stress)
    except ValueError:
        raise UserError(f"--stress must be a number in [0, 1], not {args.stress!r}") from None
    if not 0.0 <= stress <= 1.0:  # NaN fails too
        raise UserError(f"--stress must be a number in [0, 1], not {args.stress}")
    if args.hazards not in HAZARD_MODES:
        raise UserError(f"--hazards must be one of {', '.join(HAZARD_MODES)}, not {args.hazards!r}")
    return stress, args.hazards


def _register_mission_flags(r: argparse.ArgumentParser) -> None:
    """--stress and --hazards, shared by `run` and `governor` (both recorded in the mission declaration)."""
    r.add_argument("--stress", default="0", metavar="X",
                   help="the scenario's stress level in [0, 1]: more disturbances and contention (default 0)")
    r.add_argument("--hazards", default="declared", metavar="MODE",
                   help="declared or sensed. declared: the site's hazard schedule is declared with the mission (default); sensed: it is "
                        "not, and a hazard is known only once a robot reports it")


def _register_agent_flags(r: argparse.ArgumentParser) -> None:
    a = r.add_argument_group("agent", "add an agent to the mission as a declared proposal source (lockstep waits "
                                      "for its answer every epoch; what it said is recorded on the ledger)")
    a.add_argument("--agent", choices=("scripted", "openai"), metavar="BACKEND",
                   help="scripted (deterministic, seeded with the mission's seed) or openai (any OpenAI-compatible "
                        "chat-completions endpoint at --agent-url)")
    a.add_argument("--agent-url", metavar="URL", help="chat-completions base URL, e.g. http://127.0.0.1:8000/v1")
    a.add_argument("--agent-model", default="default", metavar="M", help="model name sent to the endpoint")
    a.add_argument("--agent-source", default="agent", metavar="NAME", help="the agent's source id (default agent)")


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
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up after S seconds in all: connecting, finding the mission, catching up and taking "
                        "part (exit 1 once it takes part, else one line and exit 2)")
    p.add_argument("--timing-out", metavar="FILE", help=TIMING_HELP.format(what="this robot's bid-planning time"))
    p.add_argument("--head-out", metavar="FILE",
                   help="when the robot stops taking part, write its replica's head to FILE as JSON "
                        "({\"participant\": ID, \"count\": N, \"hash\": H}), for a checker that compares "
                        "replicas with the governor's ledger; FILE's folder must exist")
    p.set_defaults(handler=_peer)


TIMING_HELP = ("when the mission ends, write {what} to FILE as JSON ({{\"participant\": ID, \"proposal_time_s\": "
               "S}}; wall-clock never enters the ledger, so `run` collects it this way; FILE's folder must exist)")


def timing_path(text: str | None, flag: str = "--timing-out") -> Path | None:
    """The FILE of `flag` (--timing-out, --head-out), its folder checked (UserError) before the participant joins."""
    if not text:
        return None
    path = Path(text)
    if not path.parent.is_dir():
        raise UserError(f"{flag} {path}: no such folder {path.parent}")
    return path


def write_timing(path: Path | None, participant: str, seconds: float) -> None:
    """Write the participant's proposal time to `path` whole (a reader never sees half a file)."""
    write_json(path, {"participant": participant, "proposal_time_s": seconds})


def write_json(path: Path | None, data: dict[str, Any]) -> None:
    """Write `data` as JSON to `path` whole (a reader never sees half a file); nothing when `path` is None."""
    if path is None:
        return
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(path)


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
    g.add_argument("--seed", type=int, default=42, help="scenario seed, a non-negative integer (default 42)")
    g.add_argument("--method", default="ours", help=f"one of {', '.join(sorted(METHODS))} (default ours)")
    g.add_argument("--ledger", required=True, metavar="PATH",
                   help="ledger file to write (its folder must exist; never overwritten without --resume)")
    g.add_argument("--listen", metavar="EP", help="listen endpoint (default tcp/127.0.0.1:7447)")
    g.add_argument("--connect", metavar="EP", help="connect to a router instead of listening")
    g.add_argument("--keys", metavar="DIR", help="key directory made by `forestboard keys`")
    g.add_argument("--resume", action="store_true", help="continue an existing ledger")
    _register_mission_flags(g)
    g.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: each epoch waits for every live robot and declared source (deterministic "
                        "ledger); realtime: takes what has arrived")
    g.add_argument("--join-timeout", type=float, default=120.0, metavar="S",
                   help="wait at most S seconds for every robot to announce itself (default 120); when no robot "
                        "at all has joined by then, exit 1 without running the mission")
    g.add_argument("--grace", type=float, default=2.0, metavar="S",
                   help="a robot whose liveliness token is gone for S seconds is lost (default 2)")
    g.add_argument("--sources", default="", metavar="A,B,...", help="declare proposal sources lockstep waits for")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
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
              f"failed checks {p.rejections:5d}{lost}", file=sys.stderr, flush=True)

    return show


def _run(args: argparse.Namespace) -> int:
    from forestboard.app.session import run_mission

    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {args.seed}")
    stress, hazards = mission_flags(args)
    t0 = time.monotonic()
    if args.insecure and args.peers == "processes":
        print("forestboard run: --insecure: plain TCP on loopback, no TLS, no access control, unsigned ledger",
              file=sys.stderr)
    result = run_mission(args.scenario, args.seed, args.method, peers=args.peers, mode=args.mode,
                         ledger=args.ledger, on_progress=_progress_printer(args.quiet),  # type: ignore[arg-type]
                         secure=not args.insecure, agent=_agent_spec(args), foxglove=args.foxglove,
                         on_live=_live_line, stress=stress, hazards=hazards)
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    m = summary["metrics"]
    rows = [
        ("scenario", f"{result.scenario} (seed {result.seed}, stress {result.stress:g}, {result.hazards} hazards)"),
        ("method", result.method),
        ("peers", f"{result.peers}, {result.processes} OS process(es), {result.mode}"),
        ("security", result.security), ("ledger", result.ledger),
        ("events", result.events), ("head hash", result.head_hash), ("state digest", result.state_digest),
        ("raw completion", f"{m['raw_completion']:.3f}"), ("safe completion", f"{m['safe_completion']:.3f}"),
        ("invalid", m["invalid"]), ("lock violations", m["lock_violations"]), ("duplicates", m["duplicates"]),
        ("abandoned", m["abandoned"]), ("disruption events", m["disruption_events"]), ("epochs", m["epochs"]),
        ("candidate evals", m["candidate_evals"]), ("decision time", f"{m['decision_time_s']:.3f} s"),
        ("proposal time", "unavailable" if m["proposal_time_s"] is None
         else f"{m['proposal_time_s']:.3f} s"),
        ("wall time", f"{time.monotonic() - t0:.1f} s"),
    ]
    for k, v in rows:
        print(f"{k:<18} {v}")
    return 0


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"a port is 0-65535, not {port}")
    return port


def _live_line(port: int) -> None:
    print(f"forestboard run: streaming live to the Foxglove app at ws://127.0.0.1:{port} (open a Foxglove "
          f"WebSocket connection there)", file=sys.stderr, flush=True)


def _agent_spec(args: argparse.Namespace) -> Any:
    from forestboard.app.session import AgentSpec

    if args.agent is None:
        if args.agent_url is not None or args.agent_source != "agent" or args.agent_model != "default":
            raise UserError("--agent-url, --agent-model and --agent-source need --agent scripted|openai")
        return None
    if args.agent == "scripted" and args.agent_url is not None:
        raise UserError("--agent-url is for --agent openai")
    return AgentSpec(backend=args.agent, source=args.agent_source, url=args.agent_url, model=args.agent_model)


def check_endpoint(endpoint: str | None, flag: str) -> None:
    """A Zenoh endpoint given on the command line is `tcp/HOST:PORT` or `tls/HOST:PORT`, port 1-65535 (UserError
    otherwise, before any session is opened)."""
    if endpoint is None:
        return
    m = _ENDPOINT.fullmatch(endpoint)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise UserError(f"{flag} {endpoint!r}: not an endpoint; expected tcp/HOST:PORT or tls/HOST:PORT "
                        f"(port 1-65535), e.g. tcp/127.0.0.1:7447")


def join_bus(pid: str, *, keys: str | None, connect: str | None, client: bool, timeout: float | None,
             mission: str | None) -> tuple[Any, str | None, str, Any]:
    """A robot's or a source's way onto the bus: (bus, mission id or None, the range key to discover it on, the
    governor's seal verifier or None). With a key directory: mutual TLS as `pid`, client mode, the mission from
    the manifest, seals checked. Without: plain TCP. Every failure is one line (UserError)."""
    check_endpoint(connect, "--connect")
    if timeout is not None and timeout <= 0:
        raise UserError(f"--timeout must be positive, not {timeout:g}")
    wait = CONNECT_WAIT_S if timeout is None else min(timeout, CONNECT_WAIT_S)
    if keys:  # the governor or router may not be listening yet: keep trying for a while
        from forestboard.commands.keys import keyed_bus_or_error, mission_or_discovery, read_manifest, verifier_or_error

        named, expr = mission_or_discovery(read_manifest(keys))
        verifier = verifier_or_error(keys)
        bus = keyed_bus_or_error(keys, pid, mode="client", lease_ms=PEER_LEASE_MS, wait=wait,
                                 connect=[connect] if connect else None)
        return bus, mission or named, expr, verifier
    from peers.bus.zenoh import ConfigError, BusUnavailable, ZenohBus, zenoh_config

    try:
        conf = zenoh_config(mode="client" if client else "peer", connect=[connect or DEFAULT_EP],
                            lease_ms=PEER_LEASE_MS)
        return ZenohBus(conf, wait=wait), mission, "fb/*/ledger/range", None
    except (BusUnavailable, ConfigError) as err:
        raise UserError(str(err)) from None


def _peer(args: argparse.Namespace) -> int:
    from peers.errors import PeerError
    from peers.robot.runner import PeerRunner, discover_mission

    deadline = None if args.timeout is None else time.monotonic() + args.timeout
    timing = timing_path(args.timing_out)
    head_out = timing_path(args.head_out, "--head-out")
    bus, mission, expr, verifier = join_bus(args.robot, keys=args.keys, connect=args.connect, client=args.client,
                                            timeout=args.timeout, mission=args.mission)

    def left(default: float) -> float:  # what is left of --timeout (every wait shares it)
        return default if deadline is None else max(0.0, deadline - time.monotonic())

    try:
        mission = mission or discover_mission(bus, timeout=left(30.0), key_expr=expr, verifier=verifier)
        runner = PeerRunner(bus, mission, args.robot, verifier=verifier, catch_up_timeout=left(120.0),
                            log=lambda m: print(f"peer {args.robot}: {m}", file=sys.stderr))
        code = runner.run(None if deadline is None else left(0.0))
        if runner.peer is not None:
            write_timing(timing, args.robot, runner.peer.t_bids)
        write_json(head_out, {"participant": args.robot, "count": runner.head[0], "hash": runner.head[1]})
        return code
    except PeerError as err:
        raise UserError(str(err)) from None
    finally:
        bus.close()


def _governor(args: argparse.Namespace) -> int:
    from forestboard.app.governor_proc import run_governor

    return run_governor(args)


def _router(args: argparse.Namespace) -> int:
    from peers.bus.zenoh import ConfigError, BusUnavailable, run_router

    check_endpoint(args.listen, "--listen")
    if args.keys:
        from forestboard.commands.keys import keyed_bus_or_error, read_manifest

        read_manifest(args.keys)
        bus = keyed_bus_or_error(args.keys, "router", mode="router", listen=[args.listen] if args.listen else None)
        where = args.listen or read_manifest(args.keys).get("endpoint", "its configured endpoint")
    else:
        try:
            bus = run_router([args.listen or "tcp/0.0.0.0:7447"])
        except (BusUnavailable, ConfigError) as err:
            raise UserError(str(err)) from None
        where = args.listen or "tcp/0.0.0.0:7447"
    mode = "mutual TLS, access control on" if args.keys else "plain TCP, no access control"
    print(f"router listening on {where} ({mode}; Ctrl-C to stop)", file=sys.stderr)
    try:
        while True:
            time.sleep(3600)
    finally:
        bus.close()
