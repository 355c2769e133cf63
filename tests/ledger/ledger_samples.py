"""Small deterministic events for the ledger tests."""

from __future__ import annotations

import msgspec

from ledger import PendingEvent


def event(i: int, kind: str = "task.assigned") -> PendingEvent:
    """A small synthetic event, deterministic in ``i``."""
    payload = msgspec.json.encode({"node": f"n{i}", "robot": f"r{i % 7}", "epoch": i // 3})
    return PendingEvent(kind, payload, 1_000_000 + i)


def events(start: int, n: int) -> list[PendingEvent]:
    """``n`` consecutive synthetic events starting at ``start``."""
    return [event(i) for i in range(start, start + n)]
