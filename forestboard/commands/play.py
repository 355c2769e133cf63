"""`forestboard play LEDGER`: republish a recorded mission in simulated time, like `ros2 bag play`: onto Zenoh
(read-only keys fb/<m>/play/<kind>) or to the Foxglove app; forestboard.app.play does it."""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from forestboard.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "play",
        help="republish a recorded mission in simulated time: onto Zenoh (read-only keys) or to Foxglove",
        description=(
            "Play LEDGER's mission in simulated time, like `ros2 bag play`: each event is sent when its "
            "simulated time comes, --rate times faster (default 1), from --start seconds on. With --connect EP: "
            "one message per event on the Zenoh keys fb/<mission>/play/<kind>, the JSON record `forestboard log "
            "--json` prints; nothing of a mission listens there, so a live mission of the same id is not "
            "touched (plain TCP: pass --insecure). With --foxglove PORT: the Foxglove view of the mission served "
            "on ws://127.0.0.1:PORT, playing from --start at --rate once the app subscribes; it ends when "
            "playback ends. The whole file is verified first; a damaged ledger plays its intact prefix onto Zenoh, "
            "with a warning, and is refused for Foxglove (one line, exit 3), as `view` does."
        ),
    )
    p.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    p.add_argument("--rate", type=float, default=1.0, metavar="X", help="playback speed factor (default 1)")
    p.add_argument("--start", type=float, default=0.0, metavar="T",
                   help="begin at simulated second T (default 0)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--connect", metavar="EP", help="publish onto Zenoh through EP (tcp/HOST:PORT)")
    where.add_argument("--foxglove", type=int, metavar="PORT",
                       help="serve to the Foxglove app on this port (0 picks a free one and prints it)")
    p.add_argument("--delay", type=float, default=1.0, metavar="S",
                   help="with --connect: seconds to wait after the link is up, for subscribers to be known "
                        "(default 1)")
    p.add_argument("--insecure", action="store_true",
                   help="with --connect: plain TCP, no TLS and no access control (required: key bundles grant "
                        "no participant the play keys)")
    p.set_defaults(handler=_play)


def _play(args: argparse.Namespace) -> int:
    from forestboard.app.play import play_foxglove, play_zenoh

    if args.connect is not None:
        if not args.insecure:
            raise UserError("--connect needs --insecure: the play keys are outside every key bundle's access "
                            "rules, so a recording is played over plain TCP only when asked")
        print("forestboard play: --insecure: plain TCP, no TLS, no access control", file=sys.stderr)
        if not args.delay >= 0:
            raise UserError(f"--delay must be a non-negative number of seconds, not {args.delay:g}")
        play_zenoh(args.ledger, args.connect, args.rate, args.start, args.delay)
        return 0
    if args.foxglove is not None and not 0 <= args.foxglove <= 65535:
        raise UserError(f"--foxglove: a port is 0-65535, not {args.foxglove}")

    def ready(port: int) -> None:
        print(f"forestboard play: serving at ws://127.0.0.1:{port}; playback starts when the Foxglove app "
              f"subscribes (open a Foxglove WebSocket connection there); Ctrl-C stops", file=sys.stderr, flush=True)

    stop = threading.Event()  # Ctrl-C / SIGTERM end the loop between two steps, never inside the server
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    play_foxglove(args.ledger, args.foxglove, args.rate, args.start, ready=ready, stop=stop)
    return 0
