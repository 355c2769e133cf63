"""The constraint lifecycle of one epoch: hazards reported, declared site windows opening, lifetimes ending.

- A reported hazard becomes a CANDIDATE keepout over its cells; its check (the reporter's sensor covers every
  cell) verifies it hard or rejects it, and a verified hazard over a node's site also holds that node
  (PROTECTIVE, `<id>-hold`) until it expires.
- A declared site-operations window (guard "window", a CANDIDATE until its `since`) opens: its check (a keepout
  on the declared schedule, from site-ops, over map cells) verifies it hard, and it holds every unfinished node
  whose site lies under it.
- A constraint whose `until` has come expires (candidates and live constraints; rejected and expired ones stay).

`sensor_covers` (reach = sensor radius + 1.5 cells, from the robot's reported position to each cell centre) is
grid geometry; its natural home is next to the belief grid's cell geometry (`governor.derive.beliefs.cell_of`)."""

from __future__ import annotations

import math

from governor.cycle.epoch import Epoch
from governor.events import ConstraintAdmitted, ConstraintChanged
from governor.model import LIVE_CONSTRAINT, TERMINAL, Attributes, Constraint, ConstraintScope, ConstraintStatus
from governor.state.state import State


def admit_hazard(ep: Epoch, rid: str, cells: tuple[int, ...], until: int | None, node: str | None) -> None:
    """A hazard becomes a candidate keepout, verified hard when the reporter's sensor covers its cells; a verified
    hazard over a node's site also holds that node (protective) until it expires. A hazard whose cells reach
    beyond the reporter's sensor is not verified, but it is not dismissed either: it is held protective until it
    expires (safety first, Assumption 1 — a temporary constraint is never optimistic over its scope), so no path
    enters it; one without an end (`until` None) is rejected, so a report cannot hold ground forever."""
    s = ep.state
    if not cells:
        return
    base = f"hz-{ep.epoch}-{rid}-{min(cells)}"
    if base in s.board.constraints:
        return
    scope = ConstraintScope(cells=tuple(sorted(set(cells))))
    cand = Constraint(id=base, type="keepout", scope=scope, guard="while-unresolved", check="sensor-covers",
                      source=rid, status=ConstraintStatus.CANDIDATE, evidence=(f"{rid}@{s.clock.tick}",), until=until,
                      safety_critical=True)
    if ep.attempt(ConstraintAdmitted(constraint=cand)) is not None:
        return
    ok = sensor_covers(ep.state, rid, cells)
    if ok:
        status, why = ConstraintStatus.VERIFIED_HARD, "sensor-covers"
    elif until is not None:
        status, why = ConstraintStatus.PROTECTIVE, "outside sensor range: held protective until it expires"
    else:
        status, why = ConstraintStatus.REJECTED, "outside sensor range and without an end"
    ep.emit(ConstraintChanged(id=base, status=status, reason=why))
    if ok and node is not None and node in s.forest.nodes:
        hold = Constraint(id=base + "-hold", type="keepout", scope=ConstraintScope(nodes=(node,), cells=scope.cells),
                          guard="while-unresolved", check="hazard-at-site", source=rid,
                          status=ConstraintStatus.PROTECTIVE, evidence=(base,), until=until, safety_critical=True)
        ep.attempt(ConstraintAdmitted(constraint=hold))


def sensor_covers(s: State, rid: str, cells: tuple[int, ...]) -> bool:
    """Every cell is on the map and its centre within the robot's sensor reach of its reported position."""
    world, robot = s.belief.world, s.board.robots.get(rid)
    if world is None or robot is None:
        return False
    w, cm = world.mu_e.width, world.mu_e.cell_m
    reach = robot.sensor_radius + cm * 1.5
    for c in cells:
        if not 0 <= c < w * world.mu_e.height:
            return False
        cx, cy = (c % w + 0.5) * cm, (c // w + 0.5) * cm
        if math.hypot(cx - robot.x, cy - robot.y) > reach:
            return False
    return True


def run_lifecycle(ep: Epoch) -> None:
    """Expire constraints whose lifetime is over, then open the declared windows whose time has come."""
    s = ep.state
    over, rejected, tick = ConstraintStatus.EXPIRED, ConstraintStatus.REJECTED, s.clock.tick
    due = sorted(cid for cid, c in s.board.constraints.items()
                 if c.until is not None and c.until <= tick and c.status is not over and c.status is not rejected)
    for cid in due:
        c = s.board.constraints[cid]
        if c.status in LIVE_CONSTRAINT or c.status is ConstraintStatus.CANDIDATE:
            ep.emit(ConstraintChanged(id=cid, status=ConstraintStatus.EXPIRED, reason="lifetime over"))
    s = ep.state
    opening = sorted(cid for cid, c in s.board.constraints.items()
                     if c.status is ConstraintStatus.CANDIDATE and c.guard == "window" and c.since is not None
                     and c.since <= tick and (c.until is None or tick < c.until))
    for cid in opening:
        _open_window(ep, s.board.constraints[cid])


def _open_window(ep: Epoch, c: Constraint) -> None:
    """A declared site-operations window opens: verified hard when it is a map keepout from site-ops, and it
    holds (protective) every unfinished node whose site lies inside it."""
    s = ep.state
    cells = c.scope.cells
    world = s.belief.world
    ok = (c.check == "site-notice" and c.source == "site-ops" and bool(cells) and world is not None
          and all(0 <= x < world.mu_e.width * world.mu_e.height for x in cells))
    status = ConstraintStatus.VERIFIED_HARD if ok else ConstraintStatus.REJECTED
    ep.emit(ConstraintChanged(id=c.id, status=status,
                              reason="site-notice: window open" if ok else "site-notice: not a map keepout"))
    if not ok or world is None:
        return
    from governor.derive.beliefs import cell_of

    inside = set(cells)

    def site_inside(a: Attributes) -> bool:
        try:
            return cell_of(world, a.x, a.y, ep.derived) in inside
        except ValueError:  # a site off the map is no site under the window
            return False

    held = sorted(nid for nid, n in s.forest.nodes.items()
                  if n.executable and n.attrs is not None and n.state not in TERMINAL and site_inside(n.attrs))
    if held:
        hold = Constraint(id=c.id + "-hold", type="keepout", scope=ConstraintScope(nodes=tuple(held), cells=cells),
                          guard="window", check="hazard-at-site", source=c.source,
                          status=ConstraintStatus.PROTECTIVE, evidence=(c.id,), until=c.until, since=c.since,
                          safety_critical=True)
        ep.attempt(ConstraintAdmitted(constraint=hold))
