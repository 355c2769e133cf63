"""How a command ends on Ctrl-C (SIGINT) and SIGTERM: within a few seconds, exit 130 / 143, one line, no traceback.

The first signal raises `KeyboardInterrupt` (SIGTERM: `Terminated`, its subclass) in the main thread, so every
clean-up a command has runs as it would on Ctrl-C: a run kills its robot processes by pid and removes its private
keys, a ledger is closed with its summary. Three things could still keep the process alive, and each is bounded:

- A clean-up that blocks (a Zenoh session that does not close): the signal also arms a watchdog; when the
  command has not returned `CLEANUP_S` seconds later, it prints its one line and leaves with `os._exit`.
- A second Ctrl-C while cleaning up: it ends the process at once, in one line (never Python's traceback of a
  KeyboardInterrupt inside a `finally`).
- Interpreter exit: Python joins every non-daemon thread before it exits, and Zenoh runs its Python callbacks on
  threads of its own that can outlive their session (measured: a Ctrl-C'd `run` once waited at exit over 10 min
  for three of them); and a signal that arrives during that teardown, once Python has reset its handlers, kills
  the process with the system's default (measured: a peer whose mission had just ended, exit -15). So once any
  command has returned and cleaned up, `exit_now` flushes the output, runs the atexit handlers (a process pool's
  workers are ended there) and leaves with `os._exit`, not waiting for them. (The watchdog and the second signal
  skip the atexit handlers: they are what may be stuck.)

The handlers are installed before the arguments are parsed (a signal during start-up ends the process the same
way) and restored when `main` returns, so `main` called in a test leaves its process as it found it."""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from types import FrameType
from typing import Any

from forestboard.errors import Terminated

CLEANUP_S = 4.0
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


class StopSignals:
    """SIGINT and SIGTERM handlers for one command line `command`, installed for the time of a `with` block."""

    def __init__(self, command: str) -> None:
        self.command = command
        self.received: signal.Signals | None = None
        self._watchdog: threading.Timer | None = None
        self._previous: dict[signal.Signals, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in EXIT_CODES:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        sig = signal.Signals(signum)
        if self.received is not None:  # a second signal while cleaning up: stop now
            exit_now(EXIT_CODES[sig], f"forestboard {self.command}: {WORDS[sig]} again; stopped before its "
                                      f"clean-up finished")
        self.received = sig
        self._watchdog = threading.Timer(CLEANUP_S, exit_now, (EXIT_CODES[sig], (
            f"forestboard {self.command}: {WORDS[sig]}; its clean-up did not finish within {CLEANUP_S:g} s")))
        self._watchdog.daemon = True
        self._watchdog.start()
        raise Terminated if sig == signal.SIGTERM else KeyboardInterrupt


def exit_now(code: int, line: str | None = None, atexit_handlers: bool = False) -> None:
    """Print `line` (if any), flush, run the atexit handlers when asked and end the process with `code`, without
    waiting for the threads still running."""
    if line is not None:
        print(line, file=sys.stderr)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed pipe: nothing more can be said
            pass
    try:
        if atexit_handlers:
            atexit._run_exitfuncs()
    finally:
        os._exit(code)
