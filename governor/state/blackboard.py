"""The governed blackboard B_t: its record types, the part of the State that holds them, and the one index of the
constraints that guard them.

Records. `TaskRecord` (b_v), `RobotRecord` (a robot with its trace Γ_r), `Lock` and `RepairRecord` are the frozen
values `State` keeps in its blackboard dicts; their field order and defaults are part of the canonical state bytes
(governor.codec), so a new field gets a default and no field changes its type.

The constraint index. Scene-temporary constraints guard the work in two ways. A *live protective hold* (status
PROTECTIVE, `until` None or later than the tick) names nodes, robots, resources, zones and cells that no proposal
may touch and that the frontier keeps off V^front; a *verified-hard coupling* (VERIFIED_HARD order/sync/mutex) ties
the intervals of the nodes it names; a verified-hard keepout forbids its cells to every path. `ConstraintIndex`
arranges the live constraints of one (constraints dict, tick) once for all of these readers: the frontier asks
`held_nodes`/`held_zones`/`held_resources`, Ω_temp/Ω_res `hard_by_node`, Ω_bd the `hold_*` tables (each key mapped
to the first holding constraint id in id order, the one a rejection names), path passability `forbidden`, and a
proposer that relaxes holds `protective`. A constraint whose `until` is at or before the tick is expired for every
reader alike. Build it through a `Derived` cache (governor.derive.cache) to share it between the readers of one state.

`Blackboard` is the State's part holding B_t's live records: task projections, robots, resources, locks, proposals
under consideration, the latest verdict per node with the count of failed predicates, and the scene constraints."""

from __future__ import annotations

import msgspec

from governor.model import Constraint, ConstraintStatus, RepairStatus, ResourceSpec, RobotStatus
from governor.proposals import Proposal, TraceEntry, Verdict

_COUPLINGS = frozenset({"order", "sync", "mutex"})


class TaskRecord(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """b_v: owner, reservation, predicted interval, diagnostics, active constraints, the commit that made it."""

    node: str
    owner: tuple[str, ...] = ()
    reservation: tuple[str, ...] = ()
    start: int | None = None
    end: int | None = None
    diagnostics: tuple[str, ...] = ()
    constraints: tuple[str, ...] = ()
    proposal: str | None = None
    progress: float = 0.0
    failed_by: tuple[str, ...] = ()  # the owners when the node last failed (a repair does not hand it straight back)


class RobotRecord(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A robot as the blackboard believes it: model, last reported pose and energy, status, trace Γ_r."""

    id: str
    caps: tuple[str, ...]
    power: float
    capacity: float
    reserve: float
    eta_e: float
    eta_t: float
    sensor_radius: float
    x: float
    y: float
    energy: float
    status: RobotStatus = RobotStatus.IDLE
    tick: int = 0
    trace: tuple[TraceEntry, ...] = ()


class Lock(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A resource lock: `node` holds `resource` for `holders` over [start, end) ticks."""

    resource: str
    node: str
    holders: tuple[str, ...]
    start: int
    end: int


class RepairRecord(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    id: str
    epoch: int
    disturbed: tuple[str, ...]
    units: tuple[str, ...]
    scope: tuple[str, ...]
    boundary: tuple[str, ...] = ()
    status: RepairStatus = RepairStatus.OPEN


class Blackboard(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """B_t's live records by key (written only through a fold draft)."""

    tasks: dict[str, TaskRecord] = {}
    robots: dict[str, RobotRecord] = {}
    resources: dict[str, ResourceSpec] = {}
    locks: dict[str, tuple[Lock, ...]] = {}
    proposals: dict[str, Proposal] = {}
    verifications: dict[str, Verdict] = {}
    rejections: dict[str, int] = {}
    constraints: dict[str, Constraint] = {}


class ConstraintIndex:
    """Live constraints at one tick: protective holds by what they cover, verified-hard couplings by node."""

    __slots__ = (
        "hold_nodes", "hold_robots", "hold_resources", "hold_zones", "hold_cells", "hard_by_node", "keepout_cells",
        "protective",
    )

    def __init__(self, constraints: dict[str, Constraint], tick: int) -> None:
        self.hold_nodes: dict[str, str] = {}
        self.hold_robots: dict[str, str] = {}
        self.hold_resources: dict[str, str] = {}
        self.hold_zones: dict[str, str] = {}
        self.hold_cells: dict[int, str] = {}
        self.hard_by_node: dict[str, list[Constraint]] = {}
        keepout: set[int] = set()
        protective: list[str] = []
        for cid in sorted(constraints):
            c = constraints[cid]
            if c.until is not None and c.until <= tick:
                continue
            if c.status is ConstraintStatus.PROTECTIVE:
                protective.append(cid)
                self._hold(cid, c)
            elif c.status is ConstraintStatus.VERIFIED_HARD:
                if c.type in _COUPLINGS:
                    for n in c.scope.nodes:
                        self.hard_by_node.setdefault(n, []).append(c)
                elif c.type == "keepout":
                    keepout.update(c.scope.cells)
        self.keepout_cells = frozenset(keepout)
        self.protective = tuple(protective)

    def _hold(self, cid: str, c: Constraint) -> None:
        sc = c.scope
        for table, keys in (
            (self.hold_nodes, sc.nodes),
            (self.hold_robots, sc.robots),
            (self.hold_resources, sc.resources),
            (self.hold_zones, sc.zones),
        ):
            for k in keys:
                table.setdefault(k, cid)
        for cell in sc.cells:
            self.hold_cells.setdefault(cell, cid)

    @property
    def forbidden(self) -> frozenset[int]:
        """Cells no path may enter: verified-hard keepouts and live protective holds."""
        return self.keepout_cells.union(self.hold_cells)

    def holds(self) -> tuple[frozenset[str], frozenset[str], frozenset[str]]:
        """The (nodes, zones, resources) named by live protective holds."""
        return frozenset(self.hold_nodes), frozenset(self.hold_zones), frozenset(self.hold_resources)
