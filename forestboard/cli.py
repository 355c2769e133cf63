"""`forestboard`: one command, a subcommand per job. Each subcommand lives in its own `cmd_*` module that
exposes `register(subparsers)`; the handler returns the process exit code. Bad input is reported as one line on
stderr with a non-zero exit, never a traceback (UserError carries the message and the code)."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from forestboard.errors import UserError
from forestboard.runtime import tune_gc

COMMAND_MODULES: tuple[str, ...] = (
    "forestboard.cmd_scenario",
    "forestboard.cmd_run",
    "forestboard.cmd_replay",
    "forestboard.cmd_bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="forestboard",
        description=(
            "Verification-gated mission-state governance for multi-robot teams. Every commit is an immutable, "
            "hash-chained ledger event; the task forest and governed blackboard at any version are rebuilt by "
            "replaying the ledger."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    tune_gc()
    try:
        code: int = args.handler(args)
    except UserError as err:
        print(f"forestboard {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print(f"forestboard {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    return code


if __name__ == "__main__":
    sys.exit(main())
