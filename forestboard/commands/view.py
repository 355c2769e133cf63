"""`forestboard view`, `export` and `render`: see a mission — served to the Foxglove app for playback, written as a
Foxglove MCAP, or drawn as a picture (PNG) and an animation (GIF).

All three read the ledger through the one verified fold (`replay.views`): a ledger damaged before the last event
a view uses is one line and exit 3, never a picture of a corrupt middle; bad flags and paths are one line and exit
2, checked before the ledger is read. foxglove-sdk and matplotlib are imported only by the command that needs
them."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from forestboard.app.ledgerio import EXIT_DAMAGED, load_view, load_view_of_prefix, prefix_warning
from forestboard.errors import UserError

DAMAGE_NOTE = f"A ledger damaged before the last event shown exits {EXIT_DAMAGED}; bad input exits 2."
PREFIX_NOTE = (f"A damaged ledger is shown up to its damage (its intact prefix), with a warning, and exits "
               f"{EXIT_DAMAGED}; with --at/--epoch below the damage it exits 0; bad input exits 2.")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    v = sub.add_parser(
        "view", help="serve a finished mission to the Foxglove app for playback",
        description=("Serve LEDGER's mission over Foxglove's WebSocket protocol for playback: connect the Foxglove "
                     "app to ws://HOST:PORT and its time bar plays, pauses and seeks the mission (map, robots, "
                     "committed paths, task sites by node state, keepouts, log, energy). Runs until Ctrl-C "
                     "(exit 130) or SIGTERM "
                     "(exit 143). "
                     + DAMAGE_NOTE))
    v.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap) written by forestboard run")
    v.add_argument("--port", type=_port, default=8765, metavar="PORT",
                   help="TCP port to listen on (default 8765; 0 picks a free port and prints it)")
    v.add_argument("--host", default="127.0.0.1", metavar="HOST",
                   help="address to listen on (default 127.0.0.1, this machine only)")
    v.set_defaults(handler=_view)

    e = sub.add_parser(
        "export", help="write a mission as a Foxglove MCAP file",
        description=("Write LEDGER's mission as a chunked, indexed MCAP in Foxglove's well-known schemas "
                     "(SceneUpdate, FrameTransforms, Log, and JSON energy, fleet status and progress channels with "
                     "their schemas), with simulated time as message time, so the Foxglove app opens it with a "
                     "working time bar. Robots move smoothly: their poses are interpolated between the recorded "
                     "ones (never past the last), headings along the motion. The "
                     "ledger stays the source of truth: this is a view of it. " + PREFIX_NOTE))
    e.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap) written by forestboard run")
    e.add_argument("--foxglove", required=True, metavar="OUT.mcap",
                   help="file to write (replaced if it exists; its folder must exist)")
    e.add_argument("--pose-hz", type=_hz, default=5.0, metavar="HZ",
                   help="robot poses per second of simulated time, interpolated on the straight line between "
                        "two recorded poses (default 5; 0: the recorded poses alone, once per epoch)")
    e.set_defaults(handler=_export)

    r = sub.add_parser(
        "render", help="draw a mission: map with trajectories beside a Gantt chart of commitments",
        description=("Draw LEDGER's mission to a PNG: the map with every robot's driven trajectory, task sites "
                     "coloured by node state, obstacles, learnt-blocked cells and keepouts, beside a Gantt chart "
                     "of the commitments (one row per robot, bars coloured by outcome, lock intervals, repairs "
                     "marked). " + PREFIX_NOTE))
    r.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap) written by forestboard run")
    r.add_argument("--png", required=True, metavar="OUT.png", help="picture to write (its folder must exist)")
    when = r.add_mutually_exclusive_group()
    when.add_argument("--at", type=_version, metavar="V",
                      help="draw the mission after its first V events (V ≥ 1: event 1 declares the mission)")
    when.add_argument("--epoch", type=_count, metavar="E", help="draw the mission at the end of epoch E")
    r.add_argument("--gif", metavar="OUT.gif", help="also animate the mission (up to --at/--epoch) to this GIF")
    r.add_argument("--frames", type=_frames, default=40, metavar="N",
                   help="frames in the GIF, spread evenly over the mission (default 40, 2..600)")
    r.add_argument("--json", action="store_true",
                   help="print one JSON object: the files written and the counts the legend shows")
    r.set_defaults(handler=_render)


def _int(text: str, lo: int, hi: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be an integer, got {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"{what} must be in {lo}..{hi}, got {value}")
    return value


def _port(text: str) -> int:
    return _int(text, 0, 65535, "port")


def _version(text: str) -> int:
    return _int(text, 1, 2**62, "version")


def _count(text: str) -> int:
    return _int(text, 0, 2**62, "value")


def _hz(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"poses per second must be a number, got {text!r}") from None
    if not 0 <= value <= 100:
        raise argparse.ArgumentTypeError(f"poses per second must be in 0..100, got {text}")
    return value


def _frames(text: str) -> int:
    return _int(text, 2, 600, "frames")


def check_output(path: str, suffix: str, ledger: str) -> str:
    """`path` as a file to write with `suffix`: UserError (exit 2) for a wrong suffix, a folder, a missing or
    unwritable folder, or the ledger itself."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{path}: is a folder; give a file name ending in {suffix}")
    if p.suffix.lower() != suffix:
        raise UserError(f"{path}: must end in {suffix}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"{path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UserError(f"{path}: folder {parent} is not writable")
    if p.exists() and Path(ledger).exists() and p.resolve() == Path(ledger).resolve():
        raise UserError(f"{path}: is the ledger itself; write the view to another file")
    return path


def _export(args: argparse.Namespace) -> int:
    out = check_output(args.foxglove, ".mcap", args.ledger)
    view, damage = load_view_of_prefix(args.ledger)
    from forestboard.view import foxglove as foxglove_out

    try:
        n = foxglove_out.export(view, out, pose_hz=args.pose_hz)
    except OSError as err:
        raise UserError(f"{out}: cannot write ({err.strerror or err})") from None
    topics = dict(foxglove_out.stream_counts(view, pose_hz=args.pose_hz))
    print(f"wrote {out}: {n} messages on {len(topics)} topics, simulated time 0–{view.seconds(view.end_tick):.0f} s "
          f"({view.mission}, version {view.version})")
    return _prefix_exit(damage, f"{out} shows versions 0..{view.version},")


def _prefix_exit(damage: str | None, what: str) -> int:
    """0 for a view of the whole ledger; the warning and exit 3 for a view of a damaged ledger's intact prefix."""
    if damage is None:
        return 0
    prefix_warning(damage, what)
    return EXIT_DAMAGED


def _render(args: argparse.Namespace) -> int:
    out = check_output(args.png, ".png", args.ledger)
    gif = check_output(args.gif, ".gif", args.ledger) if args.gif else None
    view, damage = load_view_of_prefix(args.ledger, at=args.at, epoch=args.epoch)
    from forestboard.view import render

    try:
        render.png(view, out)
        frames = render.gif(view, gif, frames=args.frames, progress=_frames_done(gif)) if gif else 0
    except OSError as err:
        raise UserError(f"cannot write the picture ({err.strerror or err})") from None
    counts = render.counts_at(view, view.end_tick)
    if args.json:
        import json

        import msgspec

        print(json.dumps({"png": out, "gif": gif, "frames": frames, "mission": view.mission,
                          "version": view.version, "tick": view.end_tick,
                          "legend": msgspec.to_builtins(counts) if counts is not None else None}))
        return _prefix_exit(damage, f"the picture shows versions 0..{view.version},")
    done = f", completed {counts.completed} of {counts.task_nodes} task nodes" if counts is not None else ""
    print(f"wrote {out}" + (f" and {gif} ({frames} frames)" if gif else "")
          + f": {view.mission} at tick {view.end_tick}, version {view.version}{done}")
    return _prefix_exit(damage, f"the picture shows versions 0..{view.version},")


def _frames_done(gif: str) -> Callable[[int, int], None]:
    """Progress of a GIF on stderr: one line a tenth of the way (on a terminal, one line kept up to date)."""
    tty = sys.stderr.isatty()

    def said(done: int, total: int) -> None:
        step = max(1, total // 10)
        if tty:
            print(f"\rrendering {gif}: frame {done}/{total}", end="\n" if done == total else "", file=sys.stderr,
                  flush=True)
        elif done % step == 0 or done == total:
            print(f"rendering {gif}: frame {done}/{total}", file=sys.stderr, flush=True)

    return said


def _view(args: argparse.Namespace) -> int:
    view = load_view(args.ledger)
    from forestboard.view import foxglove as foxglove_out

    def ready(port: int) -> None:
        print(f"serving {view.mission} (version {view.version}) for Foxglove playback at ws://{args.host}:{port}; "
              "Ctrl-C stops", file=sys.stderr, flush=True)

    import signal
    import threading

    from forestboard.errors import Terminated

    stop = threading.Event()  # Ctrl-C / SIGTERM end the playback loop between two steps, never inside the server
    received: list[int] = []

    def stopping(signum: int, _frame: object) -> None:
        received.append(signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stopping)
    try:
        foxglove_out.serve(view, args.port, host=args.host, ready=ready, stop=stop)
    except RuntimeError as err:
        raise UserError(f"cannot serve on {args.host}:{args.port}: {err}") from None
    if received:  # served until stopped: exit 130 (Ctrl-C) or 143 (SIGTERM), like every command
        raise Terminated if received[0] == signal.SIGTERM else KeyboardInterrupt
    return 0
