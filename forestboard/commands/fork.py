"""`forestboard fork LEDGER --epoch E`: the recorded mission re-run up to the start of epoch E (checked byte for byte
against the original), then another method, agent or site faults decide from there; forestboard.app.fork does it."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from forestboard.app.methods import METHODS
from forestboard.commands.flags import agent_spec, register_agent_flags
from forestboard.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = sub.add_parser(
        "fork",
        help="what if: re-run a recorded mission up to epoch E, then let another method, agent or fault decide",
        description=(
            "Fork LEDGER at the start of epoch E into a new ledger. The prefix is re-run, not copied: the world "
            "is re-simulated from the declaration, driven by the original's recorded decisions (the methods that "
            "decided it, an agent's recorded answers: a model is never asked again), and every event before the "
            "fork point must equal the original's byte for byte, else exit 3 naming the first seq that differs. "
            "Then a `forked` event names the original's head hash at E and the change, and from E on --method, "
            "--agent and the site faults (--fault, --without-fault) decide. The fork is audited like a run. Fault "
            "specs: ROBOT:breakdown@TICK[/LIFETIME], ROBOT:energy_anomaly@TICK[/SHARE], TASK:task_failure@TICK, or a "
            "schedule id (f07) for --without-fault; a spec that names no fault of the seeded schedule is refused "
            "with that schedule's robot and task faults listed (docs/whatif.md)."
        ),
    )
    r.add_argument("ledger", metavar="LEDGER", help="the recorded mission (.mcap) to fork")
    r.add_argument("--epoch", type=int, required=True, metavar="E", help="the first epoch the change decides (1..)")
    r.add_argument("--method", help=f"the method from E on (default the one deciding at E); one of "
                                    f"{', '.join(sorted(METHODS))}")
    r.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="add a robot or task fault to the site's schedule (repeatable), e.g. r05:breakdown@600/200")
    r.add_argument("--without-fault", action="append", default=[], metavar="SPEC",
                   help="remove a fault of the seeded schedule (repeatable), e.g. r05:breakdown@640 or f07")
    r.add_argument("--stress", type=_stress, metavar="X",
                   help="from E on, the robot and task faults the scenario draws at stress X (in [0, 1]) replace "
                        "the seeded ones; the map, team and tasks stay the declared ones")
    r.add_argument("--ledger", dest="out", metavar="OUT",
                   help="the fork's ledger (default runs/<original>-fork-e<E>.mcap, never overwritten)")
    r.add_argument("--peers", choices=("processes", "inproc"), default="processes",
                   help="robot peers as OS processes over Zenoh (default, like run) or threads over an in-memory bus")
    r.add_argument("--insecure", action="store_true", help="processes over plain loopback TCP, unsigned")
    r.add_argument("--json", action="store_true", help="print one JSON object at the end")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    register_agent_flags(r, "the agent that answers from E on, for a mission that declares one (before E its "
                            "recorded answers are replayed)")
    r.set_defaults(handler=_fork)


def _stress(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a stress level is in [0, 1], not {text}")
    return value


def _default_out(origin: str, epoch: int) -> Path:
    base = Path("runs") / f"{Path(origin).stem}-fork-e{epoch}"
    path, k = base.with_suffix(".mcap"), 1
    while path.exists():
        k += 1
        path = Path(f"{base}-{k}.mcap")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _fork(args: argparse.Namespace) -> int:
    from forestboard.app.fork import fork_mission
    from forestboard.app.progress import progress_printer

    if not Path(args.ledger).is_file():
        raise UserError(f"{args.ledger}: no such file")
    agent = agent_spec(args)
    out = args.out if args.out is not None else _default_out(args.ledger, args.epoch)
    t0 = time.monotonic()
    result, forked = fork_mission(args.ledger, args.epoch, out, method=args.method, agent=agent, add=args.fault,
                                  remove=args.without_fault, peers=args.peers, secure=not args.insecure,
                                  stress=args.stress,
                                  on_progress=progress_printer(args.quiet))
    wall = time.monotonic() - t0
    summary = {**result.summary(), "wall_s": wall,
               "forked": {"from": args.ledger, "epoch": forked.epoch, "seq": forked.origin_events,
                          "origin_head": forked.origin_head, "change": forked.change}}
    if args.json:
        print(json.dumps(summary))
        return 0
    m = summary["metrics"]
    rows = [("forked from", f"{args.ledger} at epoch {forked.epoch} (seq {forked.origin_events}, head "
                            f"{forked.origin_head[:16]}...)"),
            ("prefix", f"{forked.origin_events} events re-simulated, equal to the original byte for byte"),
            ("change", forked.change), ("ledger", result.ledger), ("events", result.events),
            ("head hash", result.head_hash), ("safe completion", f"{m['safe_completion']:.3f}"),
            ("invalid", f"{m['invalid']} ({m['invalid_knowable']} knowable)"),
            ("lock violations", m["lock_violations"]), ("duplicates", m["duplicates"]),
            ("abandoned", m["abandoned"]), ("epochs", m["epochs"]), ("wall time", f"{wall:.1f} s")]
    for k, v in rows:
        print(f"{k:<18} {v}")
    print(f"compare it: forestboard compare {args.ledger} {result.ledger}", file=sys.stderr)
    return 0
