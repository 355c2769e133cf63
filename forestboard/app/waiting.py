"""Saying what a participant waits for: while a blocking step runs (opening the bus to a router that may not be
up yet, finding the mission, waiting for robots to join, a lockstep barrier that does not move), one line on
stderr every `every` seconds (5 by default) names what it waits for and for how long, so a wait is never silence.

`saying(what)` runs the block with a daemon thread that calls `what(seconds_waited)` every period and prints the
line it returns (None: nothing to say this time, e.g. the mission is moving). The thread only prints; it never
touches what the block is doing, and it is stopped (and joined) when the block ends, however it ends."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

WAIT_NOTE_S = 5.0


@contextmanager
def saying(what: Callable[[float], str | None], every: float = WAIT_NOTE_S,
           stream: TextIO | None = None) -> Iterator[None]:
    """Run the block, printing `what(seconds)` every `every` seconds while it lasts."""
    stop = threading.Event()
    t0 = time.monotonic()

    def loop() -> None:
        while not stop.wait(every):
            try:
                text = what(time.monotonic() - t0)
            except Exception as err:  # a note must never break the wait it describes
                text = f"(cannot say what is awaited: {err})"
            if text:
                out = stream if stream is not None else sys.stderr
                print(text, file=out, flush=True)

    thread = threading.Thread(target=loop, name="wait-notes", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=1.0)


def unchanged(read: Callable[[], object], say: Callable[[float], str]) -> Callable[[float], str | None]:
    """A `what` that speaks only when `read()` has not changed since the last note (a wait that does not move)."""
    last: list[object] = [read()]
    since = [0.0]

    def what(s: float) -> str | None:
        now = read()
        if now != last[0]:
            last[0], since[0] = now, s
            return None
        return say(s - since[0])

    return what
