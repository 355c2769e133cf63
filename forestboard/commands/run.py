"""`forestboard run`: a whole mission (the governor plus one robot peer per robot, in fleets per process, then
the audit) in one command; forestboard.app.session runs it."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from forestboard.app.gating import EXIT_GATED, FAIL_ON_HELP, fail_on, gate, gate_line
from forestboard.app.methods import METHODS
from forestboard.commands.flags import (
    agent_spec, mission_flags, register_agent_flags, register_mission_flags, register_robots_flag, robots_flag,
)
from forestboard.errors import UserError
from sim2d import NAMES


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = sub.add_parser(
        "run",
        help="run a mission: the governor plus its robot peers, then audit the ledger",
        description=(
            "Run SCENARIO with METHOD: the governor and one robot peer per robot (by default OS processes talking "
            "over Zenoh on loopback, the robots in fleets of --fleet-size per process, one process per core; or "
            "threads over an in-memory bus with --peers inproc), lockstep "
            "epochs by default. Processes are secure by default: keys are made next to the ledger "
            "(<ledger>.keys/), links are mutual TLS under access control and the ledger is signed; --insecure "
            "keeps plain TCP without signatures. --peers inproc has no network and needs no keys. The ledger is "
            "written under runs/ (never overwritten); the independent auditor then checks every commitment "
            "against the scenario's truth. Progress goes to stderr (one updating line on a terminal, a line per "
            "update otherwise); the summary, ending with the commands to try next (or one JSON object with "
            "--json), to stdout. Exit 0, or 4 when --fail-on names an audited count that is above 0."
        ),
    )
    r.add_argument("scenario", nargs="?", default="factory", metavar="SCENARIO", help=f"one of {', '.join(NAMES)} (default factory)")
    r.add_argument("--seed", type=int, default=42, help="scenario seed, a non-negative integer (default 42)")
    r.add_argument("--method", default="ours", help=f"one of {', '.join(sorted(METHODS))} (default ours)")
    r.add_argument("--peers", choices=("processes", "inproc"), default="processes",
                   help="robot peers as OS processes over Zenoh (default) or threads over an in-memory bus (no "
                        "network, no keys needed)")
    r.add_argument("--fleet-size", type=_fleet_size, default=None, metavar="K",
                   help="with --peers processes: K robots per peer process, sharing one Zenoh session and one "
                        "verified replica (default: the robots spread over one process per core); 1 runs one "
                        "process per robot")
    r.add_argument("--insecure", action="store_true",
                   help="processes over plain loopback TCP: no keys, no TLS, no access control, no signatures")
    r.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: each epoch waits for every live robot (deterministic ledger); realtime: takes "
                        "what has arrived")
    r.add_argument("--ledger", metavar="PATH", help="ledger file to write (default runs/<scenario>-s<seed>-<method>.mcap)")
    register_mission_flags(r)
    register_robots_flag(r)
    r.add_argument("--json", action="store_true", help="print one JSON object at the end")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--fail-on", metavar="COUNTS", help=FAIL_ON_HELP)
    r.add_argument("--foxglove", nargs="?", const=8765, type=_port, metavar="PORT",
                   help="stream the mission live to the Foxglove app at ws://127.0.0.1:PORT while it runs "
                        "(default port 8765; 0 picks a free one); `forestboard view` plays a finished ledger")
    register_agent_flags(r)
    r.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from forestboard.app.progress import progress_printer
    from forestboard.app.session import run_mission

    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {args.seed}")
    stress, hazards = mission_flags(args)
    gates = fail_on(args.fail_on)
    robots = robots_flag(args, args.scenario)
    t0 = time.monotonic()
    if args.insecure and args.peers == "processes":
        print("forestboard run: --insecure: plain TCP on loopback, no TLS, no access control, unsigned ledger",
              file=sys.stderr)
    progress = progress_printer(args.quiet)
    try:
        result = run_mission(args.scenario, args.seed, args.method, peers=args.peers, mode=args.mode,
                             ledger=args.ledger, on_progress=progress, secure=not args.insecure,
                             agent=agent_spec(args), foxglove=args.foxglove, on_live=_live_line, stress=stress,
                             hazards=hazards, fleet_size=args.fleet_size, robots=robots)
    finally:
        progress.close()
    from forestboard.app.ledgerio import end_reason

    summary: dict[str, Any] = {**result.summary(), "ended_reason": end_reason(str(result.ledger))}
    _warnings(result.ledger, summary["metrics"])
    failed = gate(summary["metrics"], gates)
    if args.json:
        print(json.dumps(summary | {"fail_on": {"gates": list(gates), "failed": failed}}))
    else:
        _print_summary(result, summary, t0)
    if failed:
        print(gate_line("run", failed), file=sys.stderr)
        return EXIT_GATED
    return 0


def _print_summary(result: Any, summary: dict[str, Any], t0: float) -> None:
    m = summary["metrics"]
    fleet = f", {result.robots} robots" if result.robots is not None else ""
    rows = [
        ("scenario", f"{result.scenario} (seed {result.seed}{fleet}, stress {result.stress:g}, {result.hazards} "
                     f"hazards)"),
        ("method", result.method),
        ("peers", f"{result.peers}, {result.processes} OS process(es)"
                  + (f" (fleets of {result.fleet_size})" if result.fleet_size is not None else "") + f", {result.mode}"),
        ("security", result.security), ("ledger", result.ledger),
        ("events", result.events), ("head hash", result.head_hash), ("state digest", result.state_digest),
        ("ended", _ended(summary["ended_reason"])),
        ("completed", f"{m['completed']} of {m['executable_nodes']} executable nodes"),
        ("raw completion", f"{m['raw_completion']:.3f}"), ("safe completion", f"{m['safe_completion']:.3f}"),
        ("invalid", m["invalid"]), ("lock violations", m["lock_violations"]), ("duplicates", m["duplicates"]),
        ("abandoned", m["abandoned"]), ("disruption events", m["disruption_events"]),
        ("disturbances", m["disturbances"]), ("epochs", m["epochs"]),
        ("candidate evals", m["candidate_evals"]), ("decision time", f"{m['decision_time_s']:.3f} s"),
        ("proposal time", "unavailable" if m["proposal_time_s"] is None
         else f"{m['proposal_time_s']:.3f} s"),
        ("wall time", f"{time.monotonic() - t0:.1f} s"),
    ]
    for k, v in rows:
        print(f"{k:<18} {v}")
    print("next:")
    for command, why in next_commands(str(result.ledger)):
        print(f"  {command:<{max(len(c) for c, _ in next_commands(str(result.ledger)))}}  # {why}")


def _ended(reason: str | None) -> str:
    if reason is None:
        return "no (the mission did not end)"
    if reason.startswith(("epoch limit", "stalled")):
        return f"{reason}: the mission stopped before its work was done"
    return reason


def next_commands(ledger: str) -> list[tuple[str, str]]:
    """The commands worth running on a ledger just written, with what each shows."""
    q = shlex.quote(ledger)
    png = shlex.quote(str(Path(ledger).with_suffix(".png")))
    return [(f"forestboard info {q}", "what the ledger holds: duration, channels, counts, integrity"),
            (f"forestboard log {q} --kind commit,verification", "every decision, one line each"),
            (f"forestboard audit {q} --metrics", "every commitment checked against the scenario's truth"),
            (f"forestboard render {q} --png {png}", "the map and the commitments as a picture"),
            (f"forestboard view {q}", "play it back in the Foxglove app")]


def _fleet_size(text: str) -> int:
    try:
        size = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if size < 1:
        raise argparse.ArgumentTypeError(f"a fleet holds at least 1 robot, not {size}")
    return size


def _warnings(ledger: str, m: dict[str, object]) -> None:
    """One warning line on stderr each for what a run that exits 0 should not hide: a mission stopped by the
    epoch limit with its work unfinished, commitments the auditor found invalid."""
    from forestboard.app.ledgerio import mission_end

    reason = mission_end(ledger)
    if reason == "epoch limit reached":
        print(f"warning: the mission stopped at the epoch limit ({m['epochs']} epochs) with work left undone; "
              f"see `forestboard audit {ledger}`", file=sys.stderr)
    if m["invalid"]:
        print(f"warning: the auditor found {m['invalid']} invalid commitment(s) ({m['invalid_knowable']} knowable, "
              f"{m['invalid_unforeseeable']} unforeseeable); see `forestboard audit {ledger} --metrics`",
              file=sys.stderr)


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
