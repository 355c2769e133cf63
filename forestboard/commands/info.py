"""`forestboard info LEDGER`: what a ledger holds at a glance, like `ros2 bag info`: the mission, its simulated
duration and epochs, events per kind, robots and nodes, the file's size and snapshots, the head hash, who signed
it, and whether the chain is intact (or where it is damaged). The whole file is verified first (the same scan as
`replay`); a damaged ledger is summarised up to its intact prefix, says where the damage starts, and exits 3."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from forestboard.app.ledgerio import EXIT_DAMAGED, ledger_info
from replay.facts import fork_line


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "info",
        help="summarise a ledger: mission, duration, events per kind, robots, nodes, size, signatures, integrity",
        description=(
            "Summarise LEDGER like `ros2 bag info`: mission, scenario, seed and method; simulated duration and "
            "epochs; events per kind; robots and nodes; file size and snapshots; head hash; the keys whose seals "
            "it holds (not checked: `forestboard replay --keys DIR` proves authorship); whether the hash chain is "
            f"intact. The whole file is verified first. Exit 0 when it is intact, {EXIT_DAMAGED} when it is "
            "damaged (the summary then covers the intact prefix and names the first bad seq), 2 for bad input."
        ),
    )
    p.add_argument("ledger", metavar="LEDGER", help="ledger file (.mcap)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_info)


def _info(args: argparse.Namespace) -> int:
    out = ledger_info(args.ledger)
    if args.json:
        print(json.dumps(out))
    else:
        _print(out)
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


def _print(out: dict[str, Any]) -> None:
    m = out["mission"]
    rows: list[tuple[str, str]] = [("path", out["path"]), ("size", _size(out["size_bytes"]))]
    if m is not None:
        rows += [("mission", m["id"]), ("scenario", f"{m['scenario']}  seed {m['seed']}"), ("method", m["method"])]
        if "stress" in m:
            rows.append(("conditions", f"stress {m['stress']:g}, hazards {m['hazards']}"))
    else:
        rows.append(("mission", "none declared"))
    rows += [
        ("simulated", f"{out['simulated_s']:g} s ({out['ticks']} ticks){'' if out['ended'] else ', not ended'}"),
        ("epochs", str(out["epochs"])),
        ("events", str(out["events"])),
        ("commits", str(out["commits"])),
        ("verdicts", f"{out['verdicts']} ({out['verdicts'] - out['verdicts_rejected']} accepted, "
                     f"{out['verdicts_rejected']} rejected)"),
        ("robots", f"{len(out['robots'])}: " + " ".join(out["robots"]) if out["robots"] else "0"),
        ("nodes", f"{out['nodes']} ({out['executable_nodes']} executable)"),
        ("snapshots", f"{out['snapshots']['count']}" + (f" (versions {_span(out['snapshots']['versions'])})"
                                                       if out["snapshots"]["count"] else "")),
        ("head hash", out["head_hash"]),
        *(("forked", fork_line(f)) for f in out["forked"]),
        ("signed by", _signed(out["signed_by"])),
        ("chain", _chain(out["chain"])),
    ]
    for label, value in rows:
        print(f"{label + ':':<12}{value}")
    width = max((len(k) for k in out["events_per_kind"]), default=0)
    print("kinds:")
    for kind, n in out["events_per_kind"].items():
        print(f"  {kind:<{width}}  {n:>8}")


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
