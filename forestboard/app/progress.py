"""The progress a running governor shows on stderr (`run`, `governor`).

On a terminal it is one line that updates in place (carriage return, the line cleared to its end): the epoch of
the epoch cap, the task nodes completed with the percentage (governor.state.counts, the one definition), commits,
failed checks and an ETA estimated from the completion rate so far. Anywhere else (a pipe, a log file, CI) it is
one plain line per update. Updates come at most twice a second, so a fast mission does not flood the output; the
last one (the mission ended) is always shown, so the final line says where the mission ended (72/72, not the
71/72 of the last throttled update). Nothing with `quiet`."""

from __future__ import annotations

import sys
import time
from typing import TextIO

from governor.service.progress import Progress


class ProgressPrinter:
    """A progress hook: call it with each Progress; `close()` ends an updating line."""

    def __init__(self, quiet: bool, stream: TextIO | None = None, tty: bool | None = None) -> None:
        self.quiet = quiet
        self.stream = stream
        self.tty = tty
        self.t0 = time.monotonic()
        self.last = 0.0
        self.open_line = False

    def _out(self) -> TextIO:
        return self.stream if self.stream is not None else sys.stderr

    def _is_tty(self) -> bool:
        if self.tty is not None:
            return self.tty
        isatty = getattr(self._out(), "isatty", None)
        return bool(isatty()) if isatty is not None else False

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        if self.quiet or (now - self.last < 0.5 and not p.ended):
            return
        self.last = now
        line = progress_line(p, now - self.t0)
        out = self._out()
        if self._is_tty():
            out.write("\r" + line + "\x1b[K" + ("\n" if p.ended else ""))
            self.open_line = not p.ended
        else:
            out.write(line + "\n")
        out.flush()

    def close(self) -> None:
        """End an updating terminal line (before anything else is printed)."""
        if self.open_line:
            self._out().write("\n")
            self._out().flush()
            self.open_line = False


def progress_line(p: Progress, elapsed_s: float) -> str:
    """One progress line: epoch (of the cap), completed task nodes with %, commits, failed checks, ETA."""
    pct = 100.0 * p.completed / p.executable if p.executable else 0.0
    cap = f"/{p.max_epochs}" if p.max_epochs else ""
    lost = f"  lost {','.join(p.lost)}" if p.lost else ""
    return (f"epoch {p.epoch:5d}{cap}  completed {p.completed:4d}/{p.executable:<4d} {pct:5.1f}%  "
            f"commits {p.commits:5d}  failed checks {p.rejections:5d}  {_eta(p, pct, elapsed_s)}{lost}")


def _eta(p: Progress, pct: float, elapsed_s: float) -> str:
    if p.ended:
        return f"done in {elapsed_s:.1f} s"
    if pct <= 0.0:
        return "ETA -"
    left = elapsed_s * (100.0 - pct) / pct
    return f"ETA {left:.0f} s" if left < 120 else f"ETA {left / 60:.1f} min"


def progress_printer(quiet: bool) -> ProgressPrinter:
    """The progress hook of a command (nothing when `quiet`)."""
    return ProgressPrinter(quiet)
