"""`python -m forestboard`: the same command line as the `forestboard` script (how `run` starts its peer and
agent processes with the interpreter it runs in). A signal that arrives while the command is still being
imported ends it at once, 130 / 143 (nothing has started that needs cleaning up); from `main` on,
forestboard.stopping handles it."""

import signal
import sys


def _before_start(signum: int, _frame: object) -> None:
    print(f"forestboard: {'terminated' if signum == signal.SIGTERM else 'interrupted'}", file=sys.stderr)
    sys.exit(128 + signum)


signal.signal(signal.SIGINT, _before_start)
signal.signal(signal.SIGTERM, _before_start)

from forestboard.cli import entry  # noqa: E402

entry()
