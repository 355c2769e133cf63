"""Process-wide settings every forestboard process applies when it starts (the CLI, bench workers, benchmarks).

Garbage collection: the governor and the robot peers keep many small long-lived objects (events, state records,
replicas of the ledger) and allocate many short-lived ones per epoch. With CPython's default generation-0
threshold of 700, collections run every few hundred allocations and full collections land inside decision windows
(measured: a Small mission's decision time jumped from ~0.07 s to ~0.15 s on one seed out of three). Raising the
thresholds to (10000, 50, 50) removed those outliers and shortened whole runs by roughly 10-20% in side-by-side
runs of `bench/bench_decision.py`; memory stays bounded because reference counting frees almost everything and
the cyclic collector still runs. Logic never depends on it: ledgers are byte-identical either way.

No collections inside a decision: the governor enters `collector_paused()` around each epoch's opening and
closing (GovernorService's `deciding`). Profiled on Medium and XL, collections inside decisions took 3% / 5.5% of
decision time and freed almost nothing (the decision's garbage is freed by reference counting); the collector
runs again as soon as the decision is made, outside it, so cyclic garbage is still collected."""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator

GC_THRESHOLDS = (10000, 50, 50)


def tune_gc() -> None:
    """Apply the collector thresholds above to this process."""
    gc.set_threshold(*GC_THRESHOLDS)


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic collector off for the block (on again after it, if it was on before)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
