"""What a robot peer knows of the mission, learnt only from ledger events (docs/design.md rule 10: it never reads the
governor's state): node attributes from the declaration and groundings, the other robots' poses and committed
work from feedback and commits, the obstacles anyone reported, the cells anyone sensed free, and the keepouts the
governor made hard once it opened them. The robot's own committed work and body are `RobotPeer`'s; this is the
map and the mission it bids on."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from governor.events import (
    ClearSeen,
    ConstraintAdmitted,
    ConstraintChanged,
    Event,
    FeedbackRecorded,
    MissionDeclared,
    NodeGrounded,
    ObstacleSeen,
    RobotLost,
)
from governor.model import Anchor, Attributes, ConstraintStatus, NodeSpec, RobotStatus
from sim2d import Scenario
from sim2d.scenario import cell_of


@dataclass
class Other:
    """Another robot as the ledger shows it: last reported pose, the nodes it is committed to, lost or broken."""

    x: float
    y: float
    busy: set[str]
    lost: bool = False
    broken: bool = False


class Knowledge:
    """One robot's projection of the mission from the ledger (fed every event through `learn`)."""

    def __init__(self, decl: MissionDeclared, scn: Scenario) -> None:
        self.scn = scn
        self.width = scn.grid_shape[1]
        self.attrs: dict[str, Attributes | None] = {n.id: n.attrs for n in decl.nodes}
        self.candidates: dict[str, tuple[str, ...]] = {n.id: n.contract.candidates for n in decl.nodes}
        self.anchors: dict[str, Anchor] = {n.id: n.contract.anchor for n in decl.nodes if n.contract.anchor}
        self.parents: dict[str, str | None] = {n.id: n.parent for n in decl.nodes}
        self.scouting: dict[str, str] = {}  # scout node -> the node it scouts for
        self.others = {r.id: Other(r.x, r.y, set()) for r in decl.robots}
        self.blocked = set(decl.world.blocked) if decl.world else set()
        self.keepouts: dict[str, tuple[int, ...]] = {}
        self._pending_keepouts: dict[str, tuple[int, ...]] = {  # declared windows: hard once the governor opens them
            c.id: c.scope.cells for c in decl.constraints if c.type == "keepout"}
        surveyed = decl.world.surveyed if decl.world is not None else None
        self.surveyed: set[int] | None = None if surveyed is None else set(surveyed)
        self.sensed: set[int] = set()  # cells anyone (this robot included) reported sensed free
        self.pending_clear: set[int] = set()  # cells this robot sensed free and has not reported yet

    def learn(self, event: Event) -> None:
        """Update the projection from one ledger event (events that change none of it are ignored)."""
        match event:
            case NodeGrounded():
                if event.node in self.attrs:
                    self.attrs[event.node] = event.attrs
                for spec in event.expansion:
                    self.parents[spec.id] = spec.parent
                    self.attrs[spec.id] = spec.attrs
                    self.candidates[spec.id] = spec.contract.candidates
                    if spec.contract.anchor is not None:
                        self.anchors[spec.id] = spec.contract.anchor
            case FeedbackRecorded():
                o = self.others.get(event.robot)
                if o is not None:
                    o.x, o.y, o.broken = event.x, event.y, event.status is RobotStatus.BROKEN
                for ob in event.observations:
                    if isinstance(ob, ObstacleSeen):
                        self.blocked.update(ob.cells)
                    elif isinstance(ob, ClearSeen):
                        self.sensed.update(ob.cells)
            case ConstraintAdmitted():
                if event.constraint.type == "keepout":
                    self._pending_keepouts[event.constraint.id] = event.constraint.scope.cells
            case ConstraintChanged():
                cells = self._pending_keepouts.get(event.id)
                if event.status is ConstraintStatus.VERIFIED_HARD and cells is not None:
                    self.keepouts[event.id] = cells
                elif event.status in (ConstraintStatus.EXPIRED, ConstraintStatus.REJECTED):
                    self.keepouts.pop(event.id, None)
            case RobotLost():
                if event.robot in self.others:
                    self.others[event.robot].lost = True

    def insert(self, specs: Iterable[NodeSpec]) -> None:
        """Learn the nodes a commit inserts (a scout node: which node it scouts for)."""
        for spec in specs:
            self.parents[spec.id] = spec.parent
            self.attrs[spec.id] = spec.attrs
            if spec.id.startswith("scout."):
                self.scouting[spec.id] = spec.id[len("scout."):].rsplit(".", 1)[0]
            self.candidates[spec.id] = spec.contract.candidates

    def drop(self, node: str) -> None:
        """`node` is no longer anyone's work."""
        self.scouting.pop(node, None)
        for o in self.others.values():
            o.busy.discard(node)

    def known(self, c: int) -> bool:
        """Whether anyone knows cell `c`'s passability (surveyed, sensed free, or sensed by this robot)."""
        return self.surveyed is None or c in self.surveyed or c in self.sensed or c in self.pending_clear

    def cell(self, x: float, y: float) -> int:
        """Flat index of the cell holding the point (clamped to the grid)."""
        cx, cy = cell_of((x, y), self.scn.grid_shape, self.scn.cell_m)
        return cy * self.scn.grid_shape[1] + cx
