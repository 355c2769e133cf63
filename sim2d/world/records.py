"""What the world reports each tick: observations (something a robot perceived) and events (a change in a robot's
execution state). Records are frozen values built in a fixed order from the scenario and the commands, so a re-run
from t0 yields the same list, record for record."""

from __future__ import annotations

from typing import Literal

import msgspec

from sim2d.scenario import Cell, Grounding, Point, Rect

ObservationKind = Literal["obstacle", "path_block", "hazard", "hazard_cleared", "site", "outcome"]
EventKind = Literal[
    "arrived", "blocked", "task_done", "task_failed", "breakdown", "repaired", "energy_anomaly", "depleted"
]


class Observation(msgspec.Struct, frozen=True, kw_only=True):
    """Something a robot perceived: a hidden obstacle, a hazard (or its clearing), an ungrounded site within its
    sensor radius, or a task outcome that grounds a node. `grounding` carries the revealed truth."""

    tick: int
    robot: str
    kind: ObservationKind
    id: str
    rect: Rect | None = None
    pos: Point | None = None
    distance: float = 0.0
    grounding: Grounding | None = None


class Event(msgspec.Struct, frozen=True, kw_only=True):
    """A change in a robot's execution state."""

    tick: int
    robot: str
    kind: EventKind
    task: str | None = None
    cell: Cell | None = None
    outcome: str | None = None
    value: float = 0.0


Record = Observation | Event
