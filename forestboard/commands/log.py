"""`forestboard log LEDGER`: the ledger's events, one readable line each (like `mcap cat` / `ros2 topic echo`),
or one JSON object per line with --json; filtered by kind, robot, node and epoch range; --follow tails a ledger
that is being written. forestboard.app.eventlog reads it, replay.eventlog formats it."""

from __future__ import annotations

import argparse
import json
import os
import sys

from forestboard.errors import UserError

KINDS_HELP = ("mission-declared, epoch-started, epoch-ended, feedback, proposal-received, verification, commit, "
              "node-transitioned, node-grounded, constraint-admitted, constraint-changed, repair-scoped, "
              "branch-blocked, robot-lost, input-rejected, agent-answered, mission-ended")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "log",
        help="print a ledger's events, one line each (or JSON lines); --follow tails a ledger being written",
        description=(
            "Print LEDGER's events in order, one line each: seq, simulated time, epoch, kind and what the event "
            "says; --json prints one JSON object per line instead (the event with every field). The filters "
            "combine: --kind keeps those kinds, --robot and --node keep the events that mention that robot or "
            "node, --epochs keeps an epoch range. The whole file is verified first; a damaged ledger is shown up "
            "to its intact prefix, then one line naming the first bad seq, exit 3. --follow waits for the file, "
            "shows each event as it is appended and ends when the mission ends (or on Ctrl-C)."
        ),
    )
    p.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    p.add_argument("--kind", metavar="K,...", help=f"only these event kinds: {KINDS_HELP}")
    p.add_argument("--robot", metavar="R", help="only events that mention robot R (e.g. r03)")
    p.add_argument("--node", metavar="N", help="only events that mention node N")
    p.add_argument("--epochs", metavar="A-B", help="only epochs A to B (inclusive; 'A-' means A on, 'A' one epoch)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--follow", "-f", action="store_true",
                   help="keep reading as the ledger is written; ends when the mission ends")
    p.set_defaults(handler=_log)


def _log(args: argparse.Namespace) -> int:
    from forestboard.app.eventlog import follow, read_once, wait_note
    from replay.eventlog import EventLog, LogFilter, epoch_range, line, record

    try:
        kinds = frozenset(k.strip() for k in args.kind.split(",") if k.strip()) if args.kind else None
        keep = LogFilter(kinds=kinds, robot=args.robot, node=args.node,
                         epochs=epoch_range(args.epochs) if args.epochs else None)
    except ValueError as err:
        raise UserError(str(err)) from None
    log = EventLog(keep)
    if args.follow and not os.path.exists(args.ledger):
        print(wait_note(args.ledger), file=sys.stderr, flush=True)
    entries = follow(args.ledger, log) if args.follow else read_once(args.ledger, log)
    for entry in entries:
        print(json.dumps(record(entry)) if args.json else line(entry), flush=args.follow)
    return 0
