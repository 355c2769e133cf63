"""`forestboard peer`: one robot peer, or a fleet of them in one process, joining a governor over Zenoh
(forestboard.app.processes runs it)."""

from __future__ import annotations

import argparse

from forestboard.commands.flags import INSECURE_HELP, TIMING_HELP, security_choice


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "peer",
        help="run one robot peer, or a fleet of robots in one process (joins a governor over Zenoh)",
        description=(
            "Run robot ROBOT (--robot), or the robots of a fleet (--robots, or every robot of a fleet bundle), as "
            "peers: they connect to the governor (or a router) at EP, learn their mission from the ledger "
            "(catching up through the governor's range queryable), simulate their own bodies, execute their "
            "committed traces, report and bid each epoch, and exit 0 when the mission ends. A fleet shares one "
            "Zenoh session and one verified replica; each robot still answers on its own key and holds its own "
            "liveliness token, so it is lost alone. With --keys DIR/ID: client mode over mutual TLS as ID (a "
            "robot, or a fleet made by `forestboard keys --fleet`), and only envelopes the governor signed are "
            "applied."
        ),
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument("--robot", metavar="ID", help="one robot id, e.g. r01")
    who.add_argument("--robots", metavar="SET",
                     help="a fleet: robot ids and ranges, e.g. r01-r08 or r01-r04,r07 (default with a fleet "
                          "bundle: every robot of the fleet)")
    p.add_argument("--connect", default=None, metavar="EP",
                   help="Zenoh endpoint (default tcp/127.0.0.1:7447, or the one in ID.json5 with --keys)")
    p.add_argument("--mission", metavar="M", help="mission id (default: from the bundle's manifest with --keys, "
                                                  "else the one mission whose governor answers)")
    p.add_argument("--client", action="store_true", help="connect in client mode (through a router; always with --keys)")
    p.add_argument("--keys", metavar="BUNDLE", help="the robot's or fleet's bundle DIR/ID/ made by `forestboard keys DIR`")
    p.add_argument("--insecure", action="store_true", help=INSECURE_HELP)
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up after S seconds in all: connecting, finding the mission, catching up and taking "
                        "part (exit 1 once it takes part, else one line and exit 2)")
    p.add_argument("--timing-out", metavar="FILE",
                   help=TIMING_HELP.format(what="the bid-planning time of this robot (of a fleet: its robots, summed)"))
    p.add_argument("--head-out", metavar="FILE",
                   help="when the peer stops taking part, write its replica's head to FILE as JSON "
                        "({\"participant\": ID, \"count\": N, \"hash\": H}; a fleet adds \"robots\"), for a checker "
                        "that compares replicas with the governor's ledger; FILE's folder must exist")
    p.add_argument("--fault", action="append", default=[], metavar="ROBOT:SEQ",
                   help="fault drill: robot ROBOT of this process dies once its replica holds SEQ envelopes (its "
                        "liveliness token is withdrawn and it answers no more, as a killed robot would); the "
                        "others carry on; repeat per robot")
    p.set_defaults(handler=_peer)


def _peer(args: argparse.Namespace) -> int:
    from forestboard.app.processes import run_peer

    security_choice(args, "peer", "envelopes applied without the governor's seal")
    return run_peer(args.robot, robots=args.robots, keys=args.keys, connect=args.connect, client=args.client,
                    mission=args.mission, timeout=args.timeout, timing_out=args.timing_out,
                    head_out=args.head_out, faults=args.fault)
