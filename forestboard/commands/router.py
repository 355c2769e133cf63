"""`forestboard router`: a Zenoh router for multi-host missions (forestboard.app.processes runs it)."""

from __future__ import annotations

import argparse

from forestboard.commands.flags import INSECURE_HELP, security_choice


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    ro = sub.add_parser("router", help="run a Zenoh router for multi-host missions",
                        description="Run a Zenoh router listening on EP; governor and peers connect to it as clients. "
                                    "With --keys DIR/router: mutual TLS and the mission's access control "
                                    "(default deny).")
    ro.add_argument("--listen", default=None, metavar="EP",
                    help="listen endpoint (default tcp/0.0.0.0:7447, or the one in router.json5 with --keys)")
    ro.add_argument("--keys", metavar="BUNDLE", help="the router's bundle DIR/router/ made by `forestboard keys DIR`")
    ro.add_argument("--insecure", action="store_true", help=INSECURE_HELP)
    ro.set_defaults(handler=_router)


def _router(args: argparse.Namespace) -> int:
    from forestboard.app.processes import serve_router

    security_choice(args, "router", "anyone who reaches the port may join")
    return serve_router(args.listen, args.keys)
