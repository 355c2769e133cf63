"""What a robot perceives each tick within its sensor radius: hidden obstacles and path blocks (pymunk shape point
queries on sensor shapes), hazards (reported when their active state differs from what that robot last saw) and
the sites of ungrounded nodes.

A coarse bucket index (`BUCKET_M` squares, each listing the items within the largest sensor radius of it) keeps the
per-tick work to the few nearby items a robot has not seen yet, and a robot that neither moved nor saw a hazard
change since its last sensing is not queried again (the same query would return the same answer).
"""

from __future__ import annotations

import math
from collections.abc import Container, Iterable

import msgspec
import pymunk

from sim2d.scenario import Fault, Grounding, Point, Rect, Scenario
from sim2d.world.bodies import Bot, box
from sim2d.world.records import Observation, ObservationKind, Record

BUCKET_M = 8.0
Bounds = tuple[float, float, float, float, "Item"]


class Item(msgspec.Struct, kw_only=True):
    """A sensable thing: rect (obstacle/path_block/hazard) or point (site)."""

    kind: str
    id: str
    rect: Rect | None = None
    pos: Point | None = None
    shape: pymunk.Shape | None = None
    fault: Fault | None = None
    grounding: Grounding | None = None

    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1): the rect, or the point as a degenerate one."""
        if self.rect is not None:
            return self.rect.x0, self.rect.y0, self.rect.x1, self.rect.y1
        assert self.pos is not None
        return self.pos[0], self.pos[1], self.pos[0], self.pos[1]


class Senses:
    """What one robot has sensed so far: the items it has seen for good, the hazards as it last saw them, and
    where (pose, hazard version) it last sensed."""

    __slots__ = ("bucket", "cands", "hazard_seen", "seen", "sensed_at")

    def __init__(self) -> None:
        self.bucket: tuple[int, int] = (-1, -1)
        self.cands: list[Bounds] = []
        self.seen: set[str] = set()
        self.hazard_seen: dict[str, bool] = {}
        self.sensed_at: tuple[float, float, int] = (math.nan, math.nan, -1)


def sensables(scn: Scenario, space: pymunk.Space) -> list[Item]:
    """Every sensable item of the scenario's truth, the rects added to `space` as sensor shapes."""
    items: list[Item] = []
    for o in scn.truth.hidden_obstacles:
        items.append(Item(kind="obstacle", id=o.id, rect=o.rect, shape=box(space, o.rect, sensor=True)))
    for f in scn.faults:
        if f.kind in ("path_block", "hazard") and f.rect is not None:
            items.append(Item(kind=f.kind, id=f.id, rect=f.rect, shape=box(space, f.rect, sensor=True), fault=f))
    for g in scn.truth.groundings:
        if g.trigger == "sense" and g.site is not None:
            items.append(Item(kind="site", id=g.node, pos=g.site, grounding=g))
    return items


def index(items: Iterable[Item], reach: float) -> dict[tuple[int, int], list[Item]]:
    """Bucket -> the items within `reach` of that bucket's square."""
    out: dict[tuple[int, int], list[Item]] = {}
    for it in items:
        x0, y0, x1, y1 = it.bounds()
        for bx in range(int((x0 - reach) // BUCKET_M), int((x1 + reach) // BUCKET_M) + 1):
            for by in range(int((y0 - reach) // BUCKET_M), int((y1 + reach) // BUCKET_M) + 1):
                out.setdefault((bx, by), []).append(it)
    return out


def sense(b: Bot, s: Senses, tick: int, buckets: dict[tuple[int, int], list[Item]], active: Container[str],
          hazard_version: int, out: list[Record]) -> None:
    """Append what the bot perceives now; `active` holds the ids of the faults in force."""
    here = (b.x, b.y, hazard_version)
    if here == s.sensed_at:
        return  # nothing moved and no hazard changed: the same query would return the same answer
    s.sensed_at = here
    key = (int(b.x // BUCKET_M), int(b.y // BUCKET_M))
    if key != s.bucket:
        s.bucket = key
        s.cands = _candidates(b, s, key, buckets)
    if not s.cands:
        return
    x, y = b.x, b.y
    r2 = b.robot.sensor_radius * b.robot.sensor_radius
    found: list[Item] | None = None
    for x0, y0, x1, y1, it in s.cands:
        dx = x0 - x if x < x0 else (x - x1 if x > x1 else 0.0)
        dy = y0 - y if y < y0 else (y - y1 if y > y1 else 0.0)
        if dx * dx + dy * dy <= r2:
            if found is None:
                found = []
            found.append(it)
    if found is not None:
        for it in found:
            _perceive(b, s, it, tick, active, out)


def _candidates(b: Bot, s: Senses, key: tuple[int, int], buckets: dict[tuple[int, int], list[Item]]) -> list[Bounds]:
    r = b.robot.sensor_radius
    bx0, by0 = key[0] * BUCKET_M - r, key[1] * BUCKET_M - r
    bx1, by1 = bx0 + BUCKET_M + 2 * r, by0 + BUCKET_M + 2 * r
    out: list[Bounds] = []
    for it in buckets.get(key, ()):
        if it.id in s.seen:
            continue
        x0, y0, x1, y1 = it.bounds()
        if x1 >= bx0 and x0 <= bx1 and y1 >= by0 and y0 <= by1:
            out.append((x0, y0, x1, y1, it))
    return out


def _perceive(b: Bot, s: Senses, it: Item, tick: int, active: Container[str], out: list[Record]) -> None:
    rid = b.robot.id
    p = (b.x, b.y)
    if it.kind == "site":
        assert it.pos is not None
        s.seen.add(it.id)
        s.cands = [c for c in s.cands if c[4] is not it]
        out.append(Observation(tick=tick, robot=rid, kind="site", id=it.id, pos=it.pos,
                               distance=math.hypot(it.pos[0] - p[0], it.pos[1] - p[1]), grounding=it.grounding))
        return
    assert it.shape is not None
    if it.fault is not None and s.hazard_seen.get(it.id, False) == (it.id in active):
        return  # a fault this robot already sees as it is: nothing to report, so no query needed
    d = max(0.0, it.shape.point_query(p).distance)
    if d > b.robot.sensor_radius:
        return
    if it.fault is None:
        s.seen.add(it.id)
        s.cands = [c for c in s.cands if c[4] is not it]
        out.append(Observation(tick=tick, robot=rid, kind="obstacle", id=it.id, rect=it.rect, distance=d))
        return
    now = it.id in active
    if s.hazard_seen.get(it.id, False) != now:
        if now or it.id in s.hazard_seen:
            kind: ObservationKind = "hazard_cleared" if not now else (
                "hazard" if it.kind == "hazard" else "path_block")
            out.append(Observation(tick=tick, robot=rid, kind=kind, id=it.id, rect=it.rect, distance=d))
        s.hazard_seen[it.id] = now
