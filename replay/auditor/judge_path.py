"""Passability over the whole driven interval, for the independent auditor (replay.auditor.auditor).

Two judgements, both against truth (`replay.auditor.truth`) and both after the ledger is folded, since they need what
happened after the commit:

- pass (the claimed path): a member drives its claimed path from its departure until it arrives. A robot sets off
  on a trace entry when the entry's start has come (and not before the commit), so it departs at
  max(commit tick, entry start); the START the robot reports is that departure, not its arrival. It arrives at the
  first reported pose on the path's last cell from then on, else at the commitment's end, else at the ledger's
  last tick (a pose is reported once an epoch, so the arrival is at most one epoch late: the judged interval is
  never shorter than the driven one). Its reported poses place it along the path:
  between two consecutive anchors (the commit at cell 0, each reported pose on the path, the arrival at the last
  cell) the cells between the two path positions are on during that span, and each is checked against truth at
  every tick of the span at which true blocking changes. Without poses the whole path is on for the whole
  interval. So a window that opens over the path before the robot has crossed it makes the commitment invalid.
- drive (the trajectory actually driven): every pose the member reported in that interval that is off its
  claimed path and in a cell blocked in truth at the pose's tick.

Each failure is knowable when the ledger already held that cell blocked at that tick (`replay.auditor.knowledge`): as of
the commit for the claimed path, as of the pose's own report for the trajectory."""

from __future__ import annotations

from replay.auditor.commitment import Commitment
from replay.auditor.knowledge import Knowledge, Pose
from replay.auditor.truth import Truth


def _anchors(path: tuple[int, ...], poses: list[tuple[int, int]], depart: int, arrive: int) -> list[tuple[int, int]]:
    """(tick, path index) anchors of a member's progress along `path`; the index never goes back."""
    where = {}
    for i, c in enumerate(path):
        where.setdefault(c, i)
    out, idx = [(depart, 0)], 0
    for tick, cell in poses:
        i = where.get(cell)
        if i is None or i < idx:
            continue
        idx = i
        out.append((tick, idx))
    out.append((max(arrive, out[-1][0]), len(path) - 1))
    return out


def _arrival(c: Commitment, path: tuple[int, ...], poses: list[Pose], depart: int, last_tick: int) -> int:
    """The tick a member is at the end of its claimed path: its first reported pose there while the commitment
    lasts (`poses`), else the commitment's end, else the ledger's last tick (never before its departure)."""
    if path:
        at_site = next((p.tick for p in poses if p.cell == path[-1]), None)
        if at_site is not None:
            return max(at_site, depart)
    return max(c.ended if c.ended is not None else last_tick, depart)


def judge_driven(c: Commitment, truth: Truth, known: Knowledge, last_tick: int) -> None:
    """Add the pass and drive failures of `c` over its driven interval (each with its knowability)."""
    for robot, entry in sorted(c.entries.items()):
        path = tuple(entry.path)
        depart = max(c.tick, entry.start)
        until = max(depart, c.ended if c.ended is not None else last_tick)
        arrive = _arrival(c, path, known.poses_between(robot, depart, until), depart, last_tick)
        poses = known.poses_between(robot, depart, arrive)
        if path:
            anchors = _anchors(path, [(p.tick, p.cell) for p in poses], depart, arrive)
            for (ta, ia), (tb, ib) in zip(anchors, anchors[1:], strict=False):
                ticks = truth.changes_between(ta, tb)
                for cell in path[ia:ib + 1]:
                    bad = [t for t in ticks if truth.cell_blocked(cell, t)]
                    if bad:
                        c.fail("pass", any(known.known_blocked(cell, t, c.seq) for t in bad))
        on_path = set(path)
        for p in poses:
            if p.cell not in on_path and truth.cell_blocked(p.cell, p.tick):
                c.fail("drive", known.known_blocked(p.cell, p.tick, p.seq))
