"""What the ledger itself held at any version, in the independent auditor's terms (replay.auditor.auditor): the blocked
cells a participant had declared or reported, the declared windows, and the poses robots reported.

Why. An invalid commitment is *knowable* when what makes it invalid was already on the ledger when it was
committed, and *unforeseeable* when it was truth no participant had observed (replay.auditor.auditor). The auditor
decides that from the recorded events alone: it reads the declaration, the observations carried by feedback and
admitted constraints, and never the governor's belief code (governor.derive.beliefs, the verifier) nor its folded world.

Blocking facts, each with the sequence number of the event that recorded it (known to every later version):
- the declared obstacle cells (`MissionDeclared.world.blocked`), known from the declaration on, for every tick;
- keepout constraints (declared with the mission, or admitted later): their cells over [since, until) for a
  "window" guard, else from the recording tick on until `until` (None: for ever);
- reported observations: "obstacle" cells from their tick on, "hazard" cells from their tick until `until`.
A later "clear" report does not erase an earlier fact: the auditor asks what was known, not what was believed.

Declared windows are knowable only because the declaration holds them. In "sensed" hazard mode
(`MissionDeclared.hazards`) the declaration holds no site notice, so a scheduled hazard becomes knowable only
from the first robot report of it (or the keepout admitted from that report) on; the scenario's schedule itself
is truth, never read here."""

from __future__ import annotations

from dataclasses import dataclass, field

from governor.events import ConstraintAdmitted, Event, FeedbackRecorded, HazardSeen, MissionDeclared, ObstacleSeen
from governor.model import Constraint, cell_at

_FOREVER = 1 << 62


@dataclass(frozen=True)
class _Fact:
    seq: int  # recorded by this event: known to versions after it
    since: int  # blocked from this tick
    until: int  # ... up to (not including) this tick


@dataclass
class Pose:
    seq: int
    tick: int
    cell: int


@dataclass
class Knowledge:
    """The ledger's own recorded blocking facts and reported poses, indexed for the auditor's questions."""

    width: int
    height: int
    cell_m: float
    facts: dict[int, list[_Fact]] = field(default_factory=dict)
    poses: dict[str, list[Pose]] = field(default_factory=dict)


    def _add(self, cells: tuple[int, ...], fact: _Fact) -> None:
        for c in cells:
            self.facts.setdefault(c, []).append(fact)

    def _constraint(self, seq: int, con: Constraint, tick: int) -> None:
        if con.type != "keepout" or not con.scope.cells:
            return
        if con.guard == "window" and con.since is not None:
            fact = _Fact(seq, con.since, con.until if con.until is not None else _FOREVER)
        else:
            fact = _Fact(seq, tick, con.until if con.until is not None else _FOREVER)
        self._add(con.scope.cells, fact)

    def record(self, seq: int, event: Event, tick: int) -> None:
        """Take in what `event` (at sequence number `seq`, current tick `tick`) puts on the ledger."""
        if isinstance(event, MissionDeclared):
            if event.world is not None:
                self._add(tuple(event.world.blocked), _Fact(seq, -_FOREVER, _FOREVER))
            for con in event.constraints:
                self._constraint(seq, con, 0)
        elif isinstance(event, ConstraintAdmitted):
            self._constraint(seq, event.constraint, tick)
        elif isinstance(event, FeedbackRecorded):
            cell = cell_at(self.width, self.height, self.cell_m, event.x, event.y)
            if cell is not None:
                self.poses.setdefault(event.robot, []).append(Pose(seq, event.tick, cell))
            for ob in event.observations:
                if isinstance(ob, ObstacleSeen):
                    self._add(ob.cells, _Fact(seq, event.tick, _FOREVER))
                elif isinstance(ob, HazardSeen):
                    self._add(ob.cells, _Fact(seq, event.tick, ob.until if ob.until is not None else _FOREVER))

    def known_blocked(self, cell: int, tick: int, seq: int) -> bool:
        """Did the ledger, at the version just after event `seq`, hold that `cell` is blocked at `tick`?"""
        if not 0 <= cell < self.width * self.height:
            return True  # off the map: the declared grid says so
        return any(f.seq <= seq and f.since <= tick < f.until for f in self.facts.get(cell, ()))

    def poses_between(self, robot: str, first: int, last: int) -> list[Pose]:
        """The poses `robot` reported with first <= tick <= last, in ledger order."""
        return [p for p in self.poses.get(robot, ()) if first <= p.tick <= last]
