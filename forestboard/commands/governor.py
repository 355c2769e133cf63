"""`forestboard governor`: the governor service alone (forestboard.app.governor_proc runs it); robots join
with `forestboard peer`, declared sources with `forestboard agent`."""

from __future__ import annotations

import argparse

from forestboard.app.methods import METHODS
from forestboard.commands.flags import (
    INSECURE_HELP, mission_flags, register_mission_flags, register_robots_flag, robots_flag, security_choice,
)
from sim2d import NAMES


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    g = sub.add_parser(
        "governor",
        help="run the governor service alone (peers join with `forestboard peer`)",
        description=(
            "Run the governor for SCENARIO/--seed/--method, writing LEDGER, listening on EP (or connecting to a "
            "router). With --resume, rebuild the state from an existing LEDGER and continue where it stopped; "
            "peers re-sync from the range queryable. With --keys DIR/governor: mutual TLS, the access-control rules on "
            "its own session too, and every publication signed with the bundle's signing key; by default it then "
            "connects to the router of governor.json5 (--listen EP to be the one that listens instead)."
        ),
    )
    g.add_argument("scenario", metavar="SCENARIO", help=f"one of {', '.join(NAMES)}")
    g.add_argument("--seed", type=int, default=42, help="scenario seed, a non-negative integer (default 42)")
    g.add_argument("--method", default="ours", help=f"one of {', '.join(sorted(METHODS))} (default ours)")
    g.add_argument("--ledger", required=True, metavar="PATH",
                   help="ledger file to write (its folder must exist; never overwritten without --resume)")
    g.add_argument("--listen", metavar="EP", help="listen endpoint (default tcp/127.0.0.1:7447)")
    g.add_argument("--connect", metavar="EP", help="connect to a router instead of listening")
    g.add_argument("--keys", metavar="BUNDLE",
                   help="the governor's bundle DIR/governor/ made by `forestboard keys DIR`")
    g.add_argument("--insecure", action="store_true", help=INSECURE_HELP)
    g.add_argument("--resume", action="store_true", help="continue an existing ledger")
    register_mission_flags(g)
    register_robots_flag(g)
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


def _governor(args: argparse.Namespace) -> int:
    from forestboard.app.governor_proc import GovernorOptions, run_governor

    security_choice(args, "governor", "unsigned ledger")
    stress, hazards = mission_flags(args)
    robots = robots_flag(args, args.scenario)
    return run_governor(GovernorOptions(robots=robots,
        scenario=args.scenario, seed=args.seed, method=args.method, ledger=args.ledger, listen=args.listen,
        connect=args.connect, keys=args.keys, resume=args.resume, stress=stress, hazards=hazards,
        mode=args.mode, join_timeout=args.join_timeout, grace=args.grace, sources=args.sources, quiet=args.quiet))
