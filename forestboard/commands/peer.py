"""`forestboard peer`: one robot peer joining a governor over Zenoh (forestboard.app.processes runs it)."""

from __future__ import annotations

import argparse

from forestboard.commands.flags import INSECURE_HELP, TIMING_HELP, security_choice


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "peer",
        help="run one robot peer (joins a governor over Zenoh)",
        description=(
            "Run robot ROBOT as a peer: it connects to the governor (or a router) at EP, learns its mission from "
            "the ledger (catching up through the governor's range queryable), simulates its own body, executes "
            "its committed trace, reports and bids each epoch, and exits 0 when the mission ends. With --keys "
            "DIR/ROBOT: client mode over mutual TLS as ROBOT, and only envelopes the governor signed are applied."
        ),
    )
    p.add_argument("--robot", required=True, metavar="ID", help="robot id, e.g. r01")
    p.add_argument("--connect", default=None, metavar="EP",
                   help="Zenoh endpoint (default tcp/127.0.0.1:7447, or the one in ROBOT.json5 with --keys)")
    p.add_argument("--mission", metavar="M", help="mission id (default: from the bundle's manifest with --keys, "
                                                  "else the one mission whose governor answers)")
    p.add_argument("--client", action="store_true", help="connect in client mode (through a router; always with --keys)")
    p.add_argument("--keys", metavar="BUNDLE", help="the robot's bundle DIR/ROBOT/ made by `forestboard keys DIR`")
    p.add_argument("--insecure", action="store_true", help=INSECURE_HELP)
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up after S seconds in all: connecting, finding the mission, catching up and taking "
                        "part (exit 1 once it takes part, else one line and exit 2)")
    p.add_argument("--timing-out", metavar="FILE", help=TIMING_HELP.format(what="this robot's bid-planning time"))
    p.add_argument("--head-out", metavar="FILE",
                   help="when the robot stops taking part, write its replica's head to FILE as JSON "
                        "({\"participant\": ID, \"count\": N, \"hash\": H}), for a checker that compares "
                        "replicas with the governor's ledger; FILE's folder must exist")
    p.set_defaults(handler=_peer)


def _peer(args: argparse.Namespace) -> int:
    from forestboard.app.processes import run_peer

    security_choice(args, "peer", "envelopes applied without the governor's seal")
    return run_peer(args.robot, keys=args.keys, connect=args.connect, client=args.client, mission=args.mission,
                    timeout=args.timeout, timing_out=args.timing_out, head_out=args.head_out)
