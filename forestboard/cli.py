"""`forestboard`: one command, a subcommand per job. Each subcommand lives in its own `forestboard.commands`
module that exposes `register(subparsers)` and only parses arguments: the handler calls into `forestboard.app`,
`forestboard.evaluation` or `forestboard.view` and returns the process exit code. Bad input is reported as one line on
stderr with a non-zero exit, never a traceback (UserError carries the message and the code).

Start-up: a run imports only the module of the command it names (`COMMANDS`), and those modules import the
heavy parts (scenario generators, scipy, the peers) inside the handlers that need them, so `forestboard replay`
and `audit` start in a fraction of a second. Help, or a command that is not in the table, registers every module
so the listing and argparse's own errors are complete."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from forestboard.errors import Terminated, UserError
from forestboard.runtime import tune_gc
from forestboard.stopping import StopSignals, exit_now

COMMANDS: dict[str, str] = {
    "scenario": "forestboard.commands.scenario",
    "run": "forestboard.commands.run",
    "peer": "forestboard.commands.peer",
    "governor": "forestboard.commands.governor",
    "router": "forestboard.commands.router",
    "replay": "forestboard.commands.replay",
    "audit": "forestboard.commands.replay",
    "diff": "forestboard.commands.replay",
    "info": "forestboard.commands.info",
    "log": "forestboard.commands.log",
    "play": "forestboard.commands.play",
    "bench": "forestboard.commands.bench",
    "agent": "forestboard.commands.agent",
    "keys": "forestboard.commands.keys",
    "view": "forestboard.commands.view",
    "export": "forestboard.commands.view",
    "render": "forestboard.commands.view",
    "chaos": "forestboard.commands.chaos",
    "fork": "forestboard.commands.fork",
    "compare": "forestboard.commands.compare",
}
COMMAND_MODULES: tuple[str, ...] = tuple(dict.fromkeys(COMMANDS.values()))


def build_parser(modules: Sequence[str] = COMMAND_MODULES) -> argparse.ArgumentParser:
    """The parser with the subcommands of `modules` (default: all)."""
    parser = argparse.ArgumentParser(
        prog="forestboard",
        description=(
            "Verification-gated mission-state governance for multi-robot teams. Every commit is an immutable, "
            "hash-chained ledger event; the task forest and governed blackboard at any version are rebuilt by "
            "replaying the ledger."
        ),
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


class _Version(argparse.Action):
    """--version: the installed package's version, looked up only when asked (start-up stays lean)."""

    def __init__(self, option_strings: Sequence[str], dest: str, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            found = version("forestboard")
        except PackageNotFoundError:
            found = "unknown (not installed)"
        print(f"forestboard {found}")
        parser.exit()


def modules_for(argv: Sequence[str]) -> tuple[str, ...]:
    """The command modules a run with `argv` needs: the named command's alone, else all of them."""
    module = COMMANDS.get(argv[0]) if argv else None
    return (module,) if module is not None else COMMAND_MODULES


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    name = argv[0] if argv and argv[0] in COMMANDS else "command"
    with StopSignals(name):  # SIGINT/SIGTERM from the first moment on: exit 130/143 (forestboard.stopping)
        try:
            return _main(argv)
        except Terminated:
            print(f"forestboard {name}: terminated", file=sys.stderr)
            return 143
        except KeyboardInterrupt:
            print(f"forestboard {name}: interrupted", file=sys.stderr)
            return 130


def _main(argv: list[str]) -> int:
    if argv == ["--version"]:  # answered without registering (importing) every command module
        _Version(["--version"], "version")(argparse.ArgumentParser(prog="forestboard"))
    parser = build_parser(modules_for(argv))
    args = parser.parse_args(argv)
    tune_gc()
    try:
        code: int = args.handler(args)
    except UserError as err:
        print(f"forestboard {args.command}: error: {err}", file=sys.stderr)
        return err.exit_code
    except BrokenPipeError:
        return 0
    return code


def entry() -> None:
    """The `forestboard` script: `main`, then exit. A command that has returned has cleaned up (its ledger and
    files closed, its children ended), so it leaves without waiting for threads its libraries left running: a
    signal arriving during a slow interpreter teardown would otherwise kill it with the system's default (exit
    -2 / -15 instead of 130 / 143; forestboard.stopping)."""
    exit_now(main(), atexit_handlers=True)


if __name__ == "__main__":
    entry()
