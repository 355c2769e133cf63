"""The progress lines a running governor prints to stderr (`run`, `governor`): at most two a second, so a fast
mission does not flood the terminal, and none with `quiet`."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

from governor.service.progress import Progress


def progress_printer(quiet: bool) -> Callable[[Progress], None]:
    """A progress hook printing one line per half second of epochs (nothing when `quiet`)."""
    last = [0.0]

    def show(p: Progress) -> None:
        now = time.monotonic()
        if quiet or now - last[0] < 0.5:
            return
        last[0] = now
        lost = f"  lost {','.join(p.lost)}" if p.lost else ""
        print(f"epoch {p.epoch:5d}  completed {p.completed:4d}/{p.executable:<4d}  commits {p.commits:5d}  "
              f"failed checks {p.rejections:5d}{lost}", file=sys.stderr, flush=True)

    return show
