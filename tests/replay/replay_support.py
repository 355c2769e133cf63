"""Synthetic ledgers for the replay tests."""

from __future__ import annotations

import synthetic
from governor.service.journal import Journal


def write_mission(store, *, nodes: int = 40, robots: int = 5, seed: int = 1, every: int = 50, limit: int | None = None):
    """A synthetic mission appended event by event through the governor's journal."""
    j = Journal(store, snapshot_every=every)
    j.append([synthetic.declaration(nodes=nodes, robots=robots, seed=seed)], 0)
    for e in synthetic.drive(j.state, seed=seed, max_events=limit):
        j.append([e], 1_000_000 * j.state.clock.epoch)
    return j
