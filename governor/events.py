"""The event union: every fact the governor writes to the ledger. One module owns the union and its one decoder.

Events are facts (something was declared, reported, verified, committed), proposals are requests. Each event is a
frozen, kw_only msgspec Struct with an explicit string tag in the `kind` field; the ledger envelope's `kind` is the
same tag. Schema evolution: new fields get defaults, a field never changes type, a tag is never reused.

A robot's observations are a tagged union too (`Observation`: one Struct per kind, tagged in its own `kind`), so a
reader dispatches on the type and no observation carries the fields of another kind. They were once one Struct with a
`kind` string and the fields of all five kinds, every one encoded; that shape is not a version of this one, and a
ledger holding it is refused, not misread: its first feedback with an observation does not decode (an unknown field
such as `values` on an obstacle), so a fold stops there with BadEnvelope "seq N: payload is not a known event (...)"
and a one-line reason, as for any undecodable record (governor.fold.ledger_fold)."""

from __future__ import annotations

from typing import Union

import msgspec

from governor.model import (
    Attributes,
    BlackboardMode,
    Constraint,
    ConstraintStatus,
    NodeSpec,
    ResourceSpec,
    RobotSpec,
    RobotStatus,
    Trigger,
    WorldSpec,
)
from governor.proposals import BlackboardDelta, ForestDelta, PredEdge, Proposal, ProposalKind, Verdict


class Event(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True, tag_field="kind"):
    """Base of the union."""


class Params(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Mission parameters the verifier and cost use: risk weight β, time weight γ, epoch length, tick length."""

    beta: float = 1.0
    gamma: float = 1.0
    epoch_ticks: int = 10
    tick_s: float = 1.0
    max_epochs: int = 2000


class MissionDeclared(Event, tag="mission-declared", kw_only=True):
    """The mission: initial forest, robots, resources, prior world belief, declared constraints, and the proposal
    sources other than robots that take part in the lockstep barrier."""

    mission: str
    scenario: str
    seed: int
    method: str
    params: Params = Params()
    nodes: tuple[NodeSpec, ...]
    robots: tuple[RobotSpec, ...]
    resources: tuple[ResourceSpec, ...] = ()
    world: WorldSpec | None = None
    constraints: tuple[Constraint, ...] = ()
    # Declared proposal sources (participant ids, not robot ids) that answer every lockstep epoch. UNSET, not
    # (), when there are none: an unset field is not encoded, so a declaration without sources keeps the bytes
    # (and hashes) it had before the field existed. Read it as `tuple(decl.sources or ())`.
    sources: tuple[str, ...] | msgspec.UnsetType = msgspec.UNSET
    # The blackboard mode the mission is folded with: UNSET is the governed blackboard (and keeps the bytes a
    # governed declaration had before the field existed); "flat" keeps no ownership: evolve writes a second
    # assignment of active work instead of refusing it (governor.evolve_commit).
    blackboard: BlackboardMode | msgspec.UnsetType = msgspec.UNSET
    # The scenario's stress level in (0, 1] (disturbance and contention knob of `sim2d.generators.generate`); UNSET for 0, so
    # a declaration at stress 0 keeps its bytes. Read it as `float(decl.stress or 0.0)`.
    stress: float | msgspec.UnsetType = msgspec.UNSET
    # How the site's hazard schedule reaches the mission: UNSET ("declared", the schedule is in `constraints`) or
    # "sensed" (no site notices are declared; the hazards are known only once a robot reports one).
    hazards: str | msgspec.UnsetType = msgspec.UNSET
    # The robot count a sized scenario (the warehouse) was generated for; UNSET for a scenario of fixed size, so
    # their declarations keep their bytes. An auditor regenerates the truth with it (`robot_count_of`).
    robot_count: int | msgspec.UnsetType = msgspec.UNSET


HAZARD_MODES: tuple[str, ...] = ("declared", "sensed")


def stress_of(decl: MissionDeclared) -> float:
    """The declared stress level (0 when the declaration carries none)."""
    return float(decl.stress) if isinstance(decl.stress, int | float) else 0.0


def robot_count_of(decl: MissionDeclared) -> int | None:
    """The declared robot count of a sized scenario (None for a scenario of fixed size)."""
    return decl.robot_count if isinstance(decl.robot_count, int) else None


def hazards_of(decl: MissionDeclared) -> str:
    """The declared hazard mode: "declared" (the default) or "sensed"."""
    return decl.hazards if isinstance(decl.hazards, str) else "declared"


class EpochStarted(Event, tag="epoch-started", kw_only=True):
    """A decision epoch opens at `tick`; `frontier` is the executable frontier peers may bid on this epoch."""

    epoch: int
    tick: int
    frontier: tuple[str, ...] = ()


class EpochEnded(Event, tag="epoch-ended", kw_only=True):
    epoch: int
    tick: int
    candidates: int = 0
    commits: int = 0
    rejections: int = 0


class Sensed(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True, tag_field="kind"):
    """Base of the observation union: what a robot sensed, one Struct per kind, tagged in `kind`."""


class ObstacleSeen(Sensed, tag="obstacle", kw_only=True):
    """Cells now known blocked."""

    cells: tuple[int, ...] = ()


class ClearSeen(Sensed, tag="clear", kw_only=True):
    """Cells sensed free."""

    cells: tuple[int, ...] = ()


class TerrainMeasured(Sensed, tag="terrain", kw_only=True):
    """Measured cell costs, taken with the declared sensor noise (governor.state.belief)."""

    cells: tuple[int, ...] = ()
    values: tuple[float, ...] = ()  # measured μ_E, μ_T per cell, flattened


class HazardSeen(Sensed, tag="hazard", kw_only=True):
    """A temporary spatial danger over cells until a tick, seen near `node` (None: near no node)."""

    cells: tuple[int, ...] = ()
    until: int | None = None
    node: str | None = None


class SiteSeen(Sensed, tag="site", kw_only=True):
    """An ungrounded node's site, with the attributes and any descendants the observation reveals."""

    node: str
    attrs: Attributes | None = None
    expansion: tuple[NodeSpec, ...] = ()
    add_preds: tuple[PredEdge, ...] = ()


Observation = Union[ObstacleSeen, ClearSeen, TerrainMeasured, HazardSeen, SiteSeen]


class FeedbackRecorded(Event, tag="feedback", kw_only=True):
    """A robot's report for an epoch, as received: pose, energy, status, progress on its current node, the nodes
    it started, completed or failed since its last report, and observations. Recording it updates the robot's
    record and the world beliefs; the node transitions it implies are separate events the governor derives after
    checking that the reporter owns those nodes."""

    epoch: int
    robot: str
    tick: int
    x: float
    y: float
    energy: float
    status: RobotStatus = RobotStatus.IDLE  # never LOST: that is the governor's verdict (RobotLost)
    node: str | None = None
    progress: float = 0.0
    started: tuple[str, ...] = ()
    completed: tuple[str, ...] = ()
    failed: tuple[str, ...] = ()
    observations: tuple[Observation, ...] = ()


class NodeTransitioned(Event, tag="node-transitioned", kw_only=True):
    """A governed node-state transition (start/complete/fail from the owner, block/abandon from repair...)."""

    node: str
    trigger: Trigger
    tick: int
    robot: str | None = None
    reason: str = ""


class NodeGrounded(Event, tag="node-grounded", kw_only=True):
    """Delayed grounding: the node's attributes became known; `expansion` are the descendants it reveals and
    `add_preds` the precedence edges that appear with them. With `attrs` None the node turns out to be a composite
    whose children are the expansion (a placeholder that revealed a group of tasks)."""

    node: str
    attrs: Attributes | None = None
    expansion: tuple[NodeSpec, ...] = ()
    add_preds: tuple[PredEdge, ...] = ()
    source: str = ""
    tick: int = 0


class ProposalReceived(Event, tag="proposal-received", kw_only=True):
    """A candidate on the blackboard (B^prop). Nothing is committed by receiving it."""

    epoch: int
    proposal: Proposal


class VerificationRecorded(Event, tag="verification", kw_only=True):
    """Ω's verdict for a proposal (B^ver), one entry per predicate."""

    epoch: int
    verdict: Verdict
    nodes: tuple[str, ...] = ()
    source: str = ""


class Committed(Event, tag="commit", kw_only=True):
    """An atomic commit of a verified proposal: its ΔF and ΔB in one record (the commit rule, Eq. 5)."""

    epoch: int
    proposal: str
    proposal_kind: ProposalKind
    source: str
    coalition: tuple[str, ...] = ()
    delta_f: ForestDelta = ForestDelta()
    delta_b: BlackboardDelta = BlackboardDelta()
    cost: float = 0.0
    repair: str | None = None
    tick: int = 0


def committed(p: Proposal, *, epoch: int, tick: int) -> Committed:
    """The commit event of a verified proposal: exactly its ΔF and ΔB, nothing else."""
    return Committed(epoch=epoch, proposal=p.id, proposal_kind=p.kind, source=p.source, coalition=p.coalition,
                     delta_f=p.delta_f, delta_b=p.delta_b, cost=p.cost, repair=p.repair, tick=tick)


class ConstraintAdmitted(Event, tag="constraint-admitted", kw_only=True):
    constraint: Constraint


class ConstraintChanged(Event, tag="constraint-changed", kw_only=True):
    id: str
    status: ConstraintStatus
    reason: str = ""


class RepairScoped(Event, tag="repair-scoped", kw_only=True):
    """Bounded repair opened (Eq. 12): disturbed nodes, affected units by hard closure, the subforest it may touch,
    and the boundary it must leave intact."""

    repair: str
    epoch: int
    disturbed: tuple[str, ...]
    units: tuple[str, ...]
    scope: tuple[str, ...]
    boundary: tuple[str, ...] = ()
    reason: str = ""


class BranchBlocked(Event, tag="branch-blocked", kw_only=True):
    """No verified repair nor fallback: the affected branch waits (blocked or deferred)."""

    repair: str
    nodes: tuple[str, ...]
    reason: str = ""
    tick: int = 0


class RobotLost(Event, tag="robot-lost", kw_only=True):
    robot: str
    epoch: int
    reason: str = ""


class InputRejected(Event, tag="input-rejected", kw_only=True):
    """Input refused before it reached the blackboard: undecodable, spoofed identity, stale epoch..."""

    epoch: int
    source: str
    channel: str
    reason: str


RESPONSE_CAP = 8192  # characters of a model's response text an AgentAnswered records (the rest is cut, `truncated`)
OUTCOME_CAP = 40  # characters of an outcome, and 10 times this of its detail


class AgentAnswered(Event, tag="agent-answered", kw_only=True):
    """What a declared source's model said for an epoch, as its answer carried it: the digest of the view the
    source was handed, the response text (at most RESPONSE_CAP characters), how the source read it (`outcome`,
    `detail`) and the ids of the proposals its answer brought to the epoch (their verdicts follow as
    VerificationRecorded events). Recorded after the epoch's rejections, sorted by source; it changes no state:
    replay reads what the model said here and never asks the model again."""

    epoch: int
    source: str
    view_digest: str
    outcome: str
    response: str = ""
    truncated: bool = False
    detail: str = ""
    proposals: tuple[str, ...] = ()


class AddedFault(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A site fault a fork adds to the seeded schedule (sim2d's Fault of a robot or task kind)."""

    id: str
    kind: str  # breakdown | energy_anomaly | task_failure
    tick: int
    robot: str | None = None
    task: str | None = None
    lifetime: int | None = None
    magnitude: float = 0.0


class Forked(Event, tag="forked", kw_only=True):
    """This mission is a fork of a recorded one: every event before this one is the original's, re-simulated and
    checked byte for byte (so the chain up to here is the original's, and `origin_head` is the original's head
    hash at the fork point, `origin_events` its event count there); from epoch `epoch` (opening at `tick`) on,
    `method` decides instead of `origin_method`, with the agent backend `agent` ("" when unchanged), the site
    faults `removed` (ids of the seeded schedule) taken out and `added` put in. `change` says it in words; `origin`
    names the original's ledger file. It changes no state: the peers and the auditor read the fault changes from it."""

    epoch: int
    tick: int
    origin_head: str
    origin_events: int
    origin_method: str
    method: str
    origin: str = ""
    agent: str = ""
    removed: tuple[str, ...] = ()
    added: tuple[AddedFault, ...] = ()
    change: str = ""


class MissionEnded(Event, tag="mission-ended", kw_only=True):
    epoch: int
    tick: int
    reason: str = ""


AnyEvent = Union[
    MissionDeclared,
    EpochStarted,
    EpochEnded,
    FeedbackRecorded,
    NodeTransitioned,
    NodeGrounded,
    ProposalReceived,
    VerificationRecorded,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    RepairScoped,
    BranchBlocked,
    RobotLost,
    InputRejected,
    MissionEnded,
    AgentAnswered,
    Forked,
]

EVENT_TYPES: tuple[type[Event], ...] = AnyEvent.__args__  # type: ignore[attr-defined]
EVENT_KIND_OF: dict[type[Event], str] = {t: t.__struct_config__.tag for t in EVENT_TYPES}  # type: ignore[misc]
EVENT_KINDS: frozenset[str] = frozenset(EVENT_KIND_OF.values())

EVENT_DECODER = msgspec.json.Decoder(AnyEvent)  # the one decoder; a hot loop may call its .decode directly


def decode_event(payload: bytes | msgspec.Raw) -> Event:
    """Decode canonical JSON (bytes, or an envelope's Raw payload without copying) into its event type;
    msgspec.ValidationError / DecodeError on bad input."""
    return EVENT_DECODER.decode(payload)  # type: ignore[no-any-return]


def event_kind(event: Event) -> str:
    """The tag of an event, which is its envelope's kind."""
    return EVENT_KIND_OF[type(event)]
