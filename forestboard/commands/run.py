"""`forestboard run`: a whole mission (the governor plus one robot peer per robot, then the audit) in one
command; forestboard.app.session runs it."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING

from forestboard.app.methods import METHODS
from forestboard.commands.flags import mission_flags, register_mission_flags
from forestboard.errors import UserError
from sim2d import NAMES

if TYPE_CHECKING:
    from forestboard.app.agents import AgentSpec


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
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
    register_mission_flags(r)
    r.add_argument("--json", action="store_true", help="print one JSON object at the end")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--foxglove", nargs="?", const=8765, type=_port, metavar="PORT",
                   help="stream the mission live to the Foxglove app at ws://127.0.0.1:PORT while it runs "
                        "(default port 8765; 0 picks a free one); `forestboard view` plays a finished ledger")
    _register_agent_flags(r)
    r.set_defaults(handler=_run)


def _register_agent_flags(r: argparse.ArgumentParser) -> None:
    a = r.add_argument_group("agent", "add an agent to the mission as a declared proposal source (lockstep waits "
                                      "for its answer every epoch; what it said is recorded on the ledger)")
    a.add_argument("--agent", choices=("scripted", "openai"), metavar="BACKEND",
                   help="scripted (deterministic, seeded with the mission's seed) or openai (any OpenAI-compatible "
                        "chat-completions endpoint at --agent-url)")
    a.add_argument("--agent-url", metavar="URL", help="chat-completions base URL, e.g. http://127.0.0.1:8000/v1")
    a.add_argument("--agent-model", default="default", metavar="M", help="model name sent to the endpoint")
    a.add_argument("--agent-source", default="agent", metavar="NAME", help="the agent's source id (default agent)")


def _run(args: argparse.Namespace) -> int:
    from forestboard.app.progress import progress_printer
    from forestboard.app.session import run_mission

    if args.seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {args.seed}")
    stress, hazards = mission_flags(args)
    t0 = time.monotonic()
    if args.insecure and args.peers == "processes":
        print("forestboard run: --insecure: plain TCP on loopback, no TLS, no access control, unsigned ledger",
              file=sys.stderr)
    result = run_mission(args.scenario, args.seed, args.method, peers=args.peers, mode=args.mode,
                         ledger=args.ledger, on_progress=progress_printer(args.quiet),
                         secure=not args.insecure, agent=_agent_spec(args), foxglove=args.foxglove,
                         on_live=_live_line, stress=stress, hazards=hazards)
    summary = result.summary()
    _warnings(result.ledger, summary["metrics"])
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


def _agent_spec(args: argparse.Namespace) -> AgentSpec | None:
    """The agent --agent adds to the run (None without one); UserError for flags that need another."""
    from forestboard.app.agents import AgentSpec

    if args.agent is None:
        if args.agent_url is not None or args.agent_source != "agent" or args.agent_model != "default":
            raise UserError("--agent-url, --agent-model and --agent-source need --agent scripted|openai")
        return None
    if args.agent == "scripted" and args.agent_url is not None:
        raise UserError("--agent-url is for --agent openai")
    return AgentSpec(backend=args.agent, source=args.agent_source, url=args.agent_url, model=args.agent_model)
