"""The vocabulary of the mission state (paper appendix): node states and their transition table, node contracts
ζ(v) = (P, O, R, C, T, Z, S), grounded attributes θ_v = ⟨x, κ, W, e, ρ, φ⟩, robots, resources, world beliefs and
scene-temporary constraints ⟨τ, scope, g, φ, s, q, η, λ⟩.

Every record is a frozen msgspec Struct, so a state is a tree of immutable values held in dicts; `evolve` replaces
records instead of editing them. Everything that affects node-state transitions lives in `TRANSITIONS` below: a
trigger not listed for a state is illegal (h11-style), and raises `IllegalTransition` without touching state.

Decisions recorded here:
- θ_v's φ_v is `team`: the minimum coalition size the work needs (1 for single-robot tasks).
- ζ(v)'s resources R_v are θ_v's ρ_v once the node is grounded; an ungrounded node claims no resource yet.
- Times are integer simulation ticks; energies are in the scenario's energy unit (J in the construction maps).
- The cell of a point is `cell_at`, the governor's one rule: a point off the map has no cell (None), and each
  reader says what that means for it (the verifier refuses the claim, the auditor skips the pose). The world's side
  (sim2d, which imports nothing of the project) has its own, `sim2d.scenario.cell_of`, clamped to the map: a body
  or a sample point is on the map by construction.
- A status or mode written onto the ledger is a StrEnum (`RobotStatus`, `RepairStatus`, `BlackboardMode`): a member
  encodes to the plain string it was once written as, so typing it changed no ledger byte.
"""

from __future__ import annotations

import enum
import math

import msgspec
import numpy as np
import numpy.typing as npt


class NodeState(enum.Enum):
    OPEN = "open"
    READY = "ready"
    COMMITTED = "committed"
    RUNNING = "running"
    BLOCKED = "blocked"
    COMPLETED = "completed"
    FAILED = "failed"
    FROZEN = "frozen"
    ABANDONED = "abandoned"


class Trigger(enum.Enum):
    READY = "ready"  # grounded and every predecessor completed
    UNREADY = "unready"  # a new predecessor or a lost grounding takes readiness back
    COMMIT = "commit"  # a verified assignment
    START = "start"  # the owner reports it has begun
    COMPLETE = "complete"  # the owner reports it done (or, for a composite, all children done)
    FAIL = "fail"  # the owner reports failure
    RELEASE = "release"  # commitment withdrawn (repair, robot lost, defer)
    RETRY = "retry"  # a repair re-opens failed work
    BLOCK = "block"  # no verified repair: the branch waits
    UNBLOCK = "unblock"
    FREEZE = "freeze"  # deferred by a verified proposal
    THAW = "thaw"
    ABANDON = "abandon"  # given up for good
    CLOSE = "close"  # a composite node whose children are all completed


S, T = NodeState, Trigger
TRANSITIONS: dict[tuple[NodeState, Trigger], NodeState] = {
    (S.OPEN, T.READY): S.READY,
    (S.READY, T.UNREADY): S.OPEN,
    (S.READY, T.COMMIT): S.COMMITTED,
    (S.COMMITTED, T.START): S.RUNNING,
    (S.COMMITTED, T.COMPLETE): S.COMPLETED,
    (S.RUNNING, T.COMPLETE): S.COMPLETED,
    (S.COMMITTED, T.FAIL): S.FAILED,
    (S.RUNNING, T.FAIL): S.FAILED,
    (S.COMMITTED, T.RELEASE): S.READY,
    (S.RUNNING, T.RELEASE): S.READY,
    (S.FAILED, T.RETRY): S.READY,
    (S.OPEN, T.BLOCK): S.BLOCKED,
    (S.READY, T.BLOCK): S.BLOCKED,
    (S.FAILED, T.BLOCK): S.BLOCKED,
    (S.BLOCKED, T.UNBLOCK): S.OPEN,
    (S.OPEN, T.FREEZE): S.FROZEN,
    (S.READY, T.FREEZE): S.FROZEN,
    (S.BLOCKED, T.FREEZE): S.FROZEN,
    (S.FROZEN, T.THAW): S.OPEN,
    (S.OPEN, T.ABANDON): S.ABANDONED,
    (S.READY, T.ABANDON): S.ABANDONED,
    (S.BLOCKED, T.ABANDON): S.ABANDONED,
    (S.FAILED, T.ABANDON): S.ABANDONED,
    (S.FROZEN, T.ABANDON): S.ABANDONED,
    (S.OPEN, T.CLOSE): S.COMPLETED,
}
del S, T

TERMINAL = frozenset({NodeState.COMPLETED, NodeState.ABANDONED})
ACTIVE = frozenset({NodeState.COMMITTED, NodeState.RUNNING})


DIAGNOSTIC_PREFIXES = ("diag.", "scout.")  # surveys of ungrounded sites, scouts of unknown ground, a source's checks


def is_diagnostic(node: str) -> bool:
    """Nodes inserted by DIAGNOSE proposals: means to mission work, not mission work (nor progress on it)."""
    return node.startswith(DIAGNOSTIC_PREFIXES)


def next_state(node: str, state: NodeState, trigger: Trigger) -> NodeState:
    """The state `trigger` leads to from `state`, or IllegalTransition."""
    from governor.errors import IllegalTransition

    try:
        return TRANSITIONS[(state, trigger)]
    except KeyError:
        raise IllegalTransition(node, state.value, trigger.value) from None


class Record(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Base of every state record and event body."""


class Anchor(Record, kw_only=True):
    """Temporal anchor T_v: the work may not start before `earliest` and must end by `deadline` (ticks)."""

    earliest: int = 0
    deadline: int | None = None


class Attributes(Record, kw_only=True):
    """Grounded task attributes θ_v = ⟨x, κ, W, e, ρ, φ⟩."""

    x: float
    y: float
    caps: tuple[str, ...] = ()
    work: float = 0.0
    energy: float = 0.0
    resources: tuple[str, ...] = ()
    team: int = 1


class Contract(Record, kw_only=True):
    """Node contract ζ(v) = (preconditions, outputs, resources (θ_v.ρ), candidates, anchor, zones, summary)."""

    preconditions: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    candidates: tuple[str, ...] = ()
    anchor: Anchor | None = None
    zones: tuple[str, ...] = ()
    summary: str = ""
    safety_critical: bool = False
    site_hint: tuple[float, float] | None = None  # where an ungrounded node is expected (for a survey)


class NodeSpec(Record, kw_only=True):
    """A task-forest node as declared or inserted: structure, contract and (if grounded) attributes."""

    id: str
    parent: str | None = None
    tree: str = ""
    executable: bool = True
    preds: tuple[str, ...] = ()
    contract: Contract = Contract()
    attrs: Attributes | None = None
    expandable: bool = False  # an ungrounded node whose grounding may reveal descendants


class Node(Record, kw_only=True):
    """A node of the task forest F_t with its state χ_v and children (decomposition edges E^h)."""

    id: str
    parent: str | None
    tree: str
    executable: bool
    preds: tuple[str, ...]
    contract: Contract
    attrs: Attributes | None
    expandable: bool
    state: NodeState
    children: tuple[str, ...] = ()

    @property
    def grounded(self) -> bool:
        return self.attrs is not None


class RobotSpec(Record, kw_only=True):
    """A robot of the team M: capabilities κ_r, power P_r, energy model and start pose."""

    id: str
    caps: tuple[str, ...]
    power: float
    capacity: float
    reserve: float
    eta_e: float = 1.0
    eta_t: float = 1.0
    x: float = 0.0
    y: float = 0.0
    sensor_radius: float = 0.0


class ResourceSpec(Record, kw_only=True):
    """A non-shareable resource (workstation, lane, zone, tool) that locks protect."""

    id: str
    kind: str = "resource"
    shareable: bool = False
    zone: str | None = None


class Grid(Record, kw_only=True):
    """A row-major float64 little-endian grid (width × height cells of `cell_m` metres): the project's one grid
    record. The world simulator keeps plain numpy arrays (sim2d imports nothing of the project); a scenario's
    become Grids once, when its mission is declared (peers.convert), through `grid_from_array`."""

    width: int
    height: int
    cell_m: float
    data: bytes


def cell_at(width: int, height: int, cell_m: float, x: float, y: float) -> int | None:
    """The cell holding (x, y) metres, iy·width + ix with ix = ⌊x / cell_m⌋; None off the map or for a non-finite
    point."""
    if not (math.isfinite(x) and math.isfinite(y)):
        return None
    ix, iy = math.floor(x / cell_m), math.floor(y / cell_m)
    if not (0 <= ix < width and 0 <= iy < height):
        return None
    return iy * width + ix


def grid_array(grid: Grid) -> npt.NDArray[np.float64]:
    """The grid's values as a flat read-only float64 array (ValueError if the bytes do not match its size)."""
    if grid.width <= 0 or grid.height <= 0 or not (math.isfinite(grid.cell_m) and grid.cell_m > 0):
        raise ValueError(f"grid {grid.width}x{grid.height} with cell {grid.cell_m} m is not a map")
    if len(grid.data) != 8 * grid.width * grid.height:
        raise ValueError(f"grid {grid.width}x{grid.height} needs {8 * grid.width * grid.height} bytes")
    return np.frombuffer(grid.data, dtype="<f8")


def grid_from_array(values: npt.ArrayLike, cell_m: float) -> Grid:
    """Pack a 2-D array (rows = y) into a Grid (the inverse of `grid_array`) (ValueError if it is not 2-D)."""
    arr = np.ascontiguousarray(np.asarray(values, dtype="<f8"))
    if arr.ndim != 2:
        raise ValueError("a grid must be 2-D")
    return Grid(width=int(arr.shape[1]), height=int(arr.shape[0]), cell_m=float(cell_m), data=arr.tobytes())


class WorldSpec(Record, kw_only=True):
    """The declared prior belief: terrain cost fields μ_E, σ_E, μ_T, σ_T, the obstacles known at start and the
    cells surveyed at start."""

    mu_e: Grid
    sigma_e: Grid
    mu_t: Grid
    sigma_t: Grid
    blocked: tuple[int, ...] = ()
    # cells whose passability is known at start (surveyed); None: every cell is known. A path may cross only
    # known cells — surveyed, or sensed free since (Assumption 1: beliefs are not optimistic about passability).
    surveyed: tuple[int, ...] | None = None
    # the terrain sensor's noise, one standard deviation per field (μ_E in J/m, μ_T in s/m): the s of the update
    # rule in governor.state.belief. UNSET (not encoded): the mission has no terrain sensor and refuses terrain reports.
    sensor_sigma_e: float | msgspec.UnsetType = msgspec.UNSET
    sensor_sigma_t: float | msgspec.UnsetType = msgspec.UNSET


class CellBelief(Record, kw_only=True):
    """An observed cell: its terrain estimates after the measurements folded so far (governor.state.belief)."""

    mu_e: float
    sigma_e: float
    mu_t: float
    sigma_t: float


class RobotStatus(enum.StrEnum):
    """What a robot last reported doing; LOST is the governor's verdict on a robot that stopped reporting."""

    IDLE = "idle"
    MOVING = "moving"
    WORKING = "working"
    BROKEN = "broken"
    LOST = "lost"


UNAVAILABLE = frozenset({RobotStatus.LOST, RobotStatus.BROKEN})  # a robot no commitment may name


class RepairStatus(enum.StrEnum):
    OPEN = "open"
    REPAIRED = "repaired"
    BLOCKED = "blocked"


class BlackboardMode(enum.StrEnum):
    """How the blackboard keeps ownership: GOVERNED checks owners and locks; FLAT keeps no records that anything
    checks (the flat-BB ablation, governor.fold.board_delta, governor.derive.flatboard)."""

    GOVERNED = "governed"
    FLAT = "flat"


class ConstraintStatus(enum.Enum):
    CANDIDATE = "candidate"
    PROTECTIVE = "protective"
    VERIFIED_SOFT = "verified-soft"
    VERIFIED_HARD = "verified-hard"
    REJECTED = "rejected"
    EXPIRED = "expired"


LIVE_CONSTRAINT = frozenset(
    {ConstraintStatus.PROTECTIVE, ConstraintStatus.VERIFIED_SOFT, ConstraintStatus.VERIFIED_HARD}
)


class ConstraintScope(Record, kw_only=True):
    """What a constraint covers: nodes, resources, robots, zones and map cells."""

    nodes: tuple[str, ...] = ()
    resources: tuple[str, ...] = ()
    robots: tuple[str, ...] = ()
    zones: tuple[str, ...] = ()
    cells: tuple[int, ...] = ()


class Constraint(Record, kw_only=True):
    """A scene-temporary constraint c = ⟨τ, scope, g, φ, s, q, η, λ⟩.

    `type` τ is one of: keepout (no path may cross scope.cells), mutex (scope.nodes never overlap in time),
    order (scope.nodes[0] ends before scope.nodes[1] starts), sync (scope.nodes start together), spatial
    (scope.nodes share space and are coupled), preference (soft: ranking only). `guard` g names when it is active
    ("always", "while-unresolved", or "window": from tick `since` until `until`, a site-operations exclusion window
    declared with the mission), `check` φ the deterministic check that decides it, `until` λ the tick at which it
    expires (None: until an event resolves it)."""

    id: str
    type: str
    scope: ConstraintScope
    guard: str = "always"
    check: str = ""
    source: str = ""
    status: ConstraintStatus = ConstraintStatus.CANDIDATE
    evidence: tuple[str, ...] = ()
    until: int | None = None
    safety_critical: bool = False
    since: int | None = None


def site_notice(c: Constraint) -> bool:
    """Whether `c` is a window of the declared site schedule (a keepout from site-ops over [since, until), declared
    with the mission): mission specification every method receives, whatever its status on the blackboard."""
    return (c.type == "keepout" and c.guard == "window" and c.check == "site-notice" and c.source == "site-ops"
            and c.since is not None)


def window_open(c: Constraint, first: int, last: int) -> bool:
    """Whether window `c` ([since, until)) is open at some tick of [first, last]."""
    return c.since is not None and c.since <= last and (c.until is None or first < c.until)
