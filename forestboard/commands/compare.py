"""`forestboard compare A B`: two ledgers of the same mission side by side (forestboard.app.comparing,
replay.compare)."""

from __future__ import annotations

import argparse
import json

from forestboard.app.ledgerio import EXIT_DAMAGED


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    r = sub.add_parser(
        "compare",
        help="two ledgers of the same mission side by side: first difference, commitments per epoch, metrics",
        description=(
            "Compare ledgers A and B of the same scenario, seed and stress (a fork and its original, or two "
            "methods): the first seq at which they differ, the fork point when one was forked from the other, per "
            "epoch the commitments only in A, only in B and in both (and which of one's the other's gate refused), "
            "and the audited metrics side by side with B - A (safe completion, knowable and unforeseeable invalid, "
            "lock, duplicates, abandoned, disruption, energy, makespan). Both are verified first: exit "
            f"{EXIT_DAMAGED} for a damaged ledger, 2 for bad input or two different missions."
        ),
    )
    r.add_argument("a", metavar="A", help="ledger A (.mcap)")
    r.add_argument("b", metavar="B", help="ledger B (.mcap)")
    r.add_argument("--json", action="store_true", help="print one JSON object (every differing epoch)")
    r.add_argument("--png", metavar="OUT", help="draw both missions (maps and Gantt charts) with the fork point")
    r.add_argument("--epochs", type=int, default=12, metavar="N", help="differing epochs listed in text (default 12)")
    r.set_defaults(handler=_compare)


def _compare(args: argparse.Namespace) -> int:
    from forestboard.app.comparing import compare_files
    from replay.compare import compare_lines

    out = compare_files(args.a, args.b, args.png)
    if args.json:
        print(json.dumps(out))
    else:
        print("\n".join(compare_lines(out, limit=max(0, args.epochs))))
    return 0
