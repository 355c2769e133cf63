"""`forestboard info FILE`: what a ledger holds at a glance, like `ros2 bag info`: the mission, its start, end
and duration in simulated time, whether and why it ended, epochs, events per kind, robots and nodes (the counts
of governor.state.counts), the MCAP channels with their message counts and schemas, the file's size and
snapshots, the head hash, who signed it, and whether the chain is intact (or where it is damaged). The whole file
is verified first (the same scan as `replay`); a damaged ledger is summarised up to its intact prefix, says where
the damage starts, and exits 3. Any other MCAP file (a Foxglove export) gets its channels, counts, schemas and
time span on stdout, and one line on stderr that it is not a ledger, exit 2 (a ledger command was given another
file: nothing in it is checked); a file that is not MCAP is one line, exit 2."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from forestboard.app.ledgerio import EXIT_DAMAGED, file_info
from replay.facts import fork_line


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "info",
        help="summarise a ledger like ros2 bag info: start, end, why it ended, channels, counts, size, integrity",
        description=(
            "Summarise LEDGER like `ros2 bag info`: mission, scenario, seed and method; start, end and duration "
            "in simulated time, and whether and why the mission ended; epochs; events per kind; robots, task "
            "nodes and completed; the MCAP channels with message counts and schemas; file size and snapshots; "
            "head hash; the keys whose seals it holds (not checked: `forestboard replay --keys DIR` proves "
            "authorship); whether the hash chain is intact. The whole file is verified first. Exit 0 when it is "
            f"intact, {EXIT_DAMAGED} when it is damaged (the summary then covers the intact prefix and names the "
            "first bad seq), 2 for bad input. Any other MCAP file (a Foxglove export) is listed by channel, "
            "with one line saying it is not a ledger, exit 2."
        ),
    )
    p.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_info)


def _info(args: argparse.Namespace) -> int:
    out = file_info(args.ledger)
    if args.json:
        print(json.dumps(out))
    elif out["ledger"]:
        _print(out)
    else:
        _print_other(out)
    if not out["ledger"]:
        print(f"forestboard info: {args.ledger}: {out['note']}", file=sys.stderr)
        return 2
    chain = out["chain"]
    if not chain["intact"]:
        bad = chain["first_bad_seq"]
        print(f"forestboard info: {args.ledger}: ledger damaged at seq {bad}: {chain['reason']}; {bad} events "
              f"intact", file=sys.stderr)
        return EXIT_DAMAGED
    return 0


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} B" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"


def _storage(mc: dict[str, Any]) -> str:
    whole = "" if mc["complete"] else "; no summary section (torn or still being written): counted record by record"
    return f"mcap, profile {mc['profile'] or '-'}, written by {mc['library'] or '-'}{whole}"


def _ended(out: dict[str, Any]) -> str:
    if out["ended"]:
        return f"yes: {out['ended_reason'] or 'ended'}"
    return (f"no: the ledger stops in epoch {out['epochs']} without a mission-ended event (the run was "
            f"interrupted or crashed, or it is still being written)")


def _print(out: dict[str, Any]) -> None:
    m, c = out["mission"], out["counts"]
    rows: list[tuple[str, str]] = [("path", out["path"]), ("size", _size(out["size_bytes"])),
                                   ("storage", _storage(out["mcap"]))]
    if m is not None:
        rows += [("mission", m["id"]), ("scenario", f"{m['scenario']}  seed {m['seed']}"), ("method", m["method"])]
        if "stress" in m:
            rows.append(("conditions", f"stress {m['stress']:g}, hazards {m['hazards']}"))
    else:
        rows.append(("mission", "none declared"))
    rows += [
        ("start", f"{out['start_s']:g} s simulated (tick 0)"),
        ("end", f"{out['end_s']:g} s simulated (tick {out['ticks']})"),
        ("duration", f"{out['end_s'] - out['start_s']:g} s simulated ({out['ticks']} ticks)"),
        ("ended", _ended(out)),
        ("epochs", str(out["epochs"])),
        ("events", str(out["events"])),
        ("commits", str(out["commits"])),
        ("verdicts", f"{out['verdicts']} ({out['verdicts'] - out['verdicts_rejected']} accepted, "
                     f"{out['verdicts_rejected']} rejected proposals; {c['failed_checks']} failed checks)"),
        ("robots", f"{len(out['robots'])}: " + " ".join(out["robots"]) if out["robots"] else "0"),
        ("nodes", f"{out['nodes']}: {c['task_nodes']} task nodes, {c['surveys_and_scouts']} surveys and scouts, "
                  f"the rest composite"),
        ("completed", f"{c['completed']} of {c['task_nodes']} task nodes"),
        ("disturbed", f"{c['disturbances']} disturbances (repairs opened)"),
        ("snapshots", f"{out['snapshots']['count']}" + (f" (versions {_span(out['snapshots']['versions'])})"
                                                       if out["snapshots"]["count"] else "")),
        ("head hash", out["head_hash"]),
        *(("forked", fork_line(f)) for f in out["forked"]),
        ("signed by", _signed(out["signed_by"])),
        ("chain", _chain(out["chain"])),
    ]
    for label, value in rows:
        print(f"{label + ':':<12}{value}")
    _print_channels(out["mcap"])
    print(f"  (a ledger message is one appended batch: {out['events']} events in all, by kind below)")
    width = max((len(k) for k in out["events_per_kind"]), default=0)
    print("kinds:")
    for kind, n in out["events_per_kind"].items():
        print(f"  {kind:<{width}}  {n:>8}")


def _print_channels(mc: dict[str, Any]) -> None:
    print(f"channels:   {len(mc['channels'])} ({mc['messages']} messages)")
    width = max((len(ch["topic"]) for ch in mc["channels"]), default=0)
    for ch in mc["channels"]:
        kind = f"{ch['schema'] or '(no schema)'} ({ch['schema_encoding'] or ch['message_encoding']})"
        print(f"  {ch['topic']:<{width}}  {ch['messages']:>8} msgs  {kind}  {ch['message_encoding']}")


def _print_other(out: dict[str, Any]) -> None:
    mc = out["mcap"]
    rows = [("path", out["path"]), ("size", _size(out["size_bytes"])), ("storage", _storage(mc)),
            ("ledger", "no: " + out["note"] + " (no chain, mission or counts to show)")]
    if mc.get("duration_s") is not None:
        rows += [("start", f"{mc['start_ns'] / 1e9:g} s"), ("end", f"{mc['end_ns'] / 1e9:g} s"),
                 ("duration", f"{mc['duration_s']:g} s")]
    if mc["metadata"]:
        rows.append(("metadata", ", ".join(mc["metadata"])))
    for label, value in rows:
        print(f"{label + ':':<12}{value}")
    _print_channels(mc)


def _span(versions: list[int]) -> str:
    return ", ".join(map(str, versions)) if len(versions) <= 4 else f"{versions[0]}, {versions[1]}, … {versions[-1]}"


def _signed(s: dict[str, Any]) -> str:
    if not s["seals"]:
        return "not signed (no seals)"
    keys = ", ".join(f"{k[:16]}… ({n} seals)" for k, n in s["keys"].items())
    return f"{keys}; not checked (pass --keys DIR to `forestboard replay` to check)"


def _chain(c: dict[str, Any]) -> str:
    if c["intact"]:
        return "intact" + (f" ({c['note']})" if c["note"] else "")
    return f"DAMAGED at seq {c['first_bad_seq']}: {c['reason']}"
