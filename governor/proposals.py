"""Typed proposals p = ⟨α, S, C, ΔF, ΔB, J⟩ and the verdicts the verifier Ω returns for them.

A proposal is a request: any source (a robot's bid, an allocator, a language-model planner) may send one, and it
changes nothing until the verifier accepts it and the governor commits it as one event. Its effect is spelled out
as explicit deltas (ΔF on the forest, ΔB on the blackboard) so that the verifier judges exactly what would be
written, and the commit writes exactly what was judged. The claims carry what the proposer asserts about travel
(the path it will drive, its energy and time) so that verification evaluates a claim instead of searching.

A proposal id makes re-sending idempotent: the blackboard remembers committed ids and Ω_dep rejects a repeat.
`version` is the ledger version the proposal was made against (stale proposals are fenced by the verifier).

"The nodes a proposal touches" lives here, in the three senses the code needs (each a superset of the one before):
`written_nodes` — the nodes whose state (ΔF changes) or task record (ΔB tasks) the deltas write, which is where
ownership can change; `nodes_of` — those plus the proposal's scope S, the nodes a verdict is recorded against;
`delta_nodes` — every node any ΔF or ΔB item names (inserted nodes, new edges, locks, trace entries), the nodes whose
history the proposal belongs to. The verifier's Ω_bd keeps its own touched set on purpose: it adds locks granted and
traces added, counts the parent of an inserted node but not the inserted node itself (new nodes cannot touch
completed work), and is judged against the repair scope, so it is not any of these three."""

from __future__ import annotations

import enum

from governor.model import Constraint, ConstraintStatus, NodeSpec, Record, Trigger


class ProposalKind(enum.Enum):
    ASSIGN = "assign"
    DEFER = "defer"
    SWAP = "swap"
    INSERT = "insert"
    DIAGNOSE = "diagnose"
    RELAX = "relax"
    REPAIR = "repair"
    CONSTRAINT = "constraint"


class NodeChange(Record, kw_only=True):
    """ΔF item: apply `trigger` to `node`."""

    node: str
    trigger: Trigger


class PredEdge(Record, kw_only=True):
    """ΔF item: a new precedence edge pred → node."""

    node: str
    pred: str


class ForestDelta(Record, kw_only=True):
    """ΔF: node-state triggers, inserted nodes (diagnostic branches, rework) and new precedence edges."""

    changes: tuple[NodeChange, ...] = ()
    insert: tuple[NodeSpec, ...] = ()
    add_preds: tuple[PredEdge, ...] = ()


class TaskUpdate(Record, kw_only=True):
    """ΔB item: the node-anchored record b_v after the commit (owner, reservation, predicted interval)."""

    node: str
    owner: tuple[str, ...] = ()
    reservation: tuple[str, ...] = ()
    start: int | None = None
    end: int | None = None
    diagnostics: tuple[str, ...] = ()


class LockGrant(Record, kw_only=True):
    """ΔB item: a lock on a non-shareable resource for `node`, held by `holders` over [start, end)."""

    resource: str
    node: str
    holders: tuple[str, ...]
    start: int
    end: int


class LockRelease(Record, kw_only=True):
    resource: str
    node: str


class TraceEntry(Record, kw_only=True):
    """One action a_{r,k} of a robot's committed trace Γ_r: go to `node` along `path`, work over [start, end)."""

    node: str
    start: int
    end: int
    energy: float
    path: tuple[int, ...] = ()


class TraceAdd(Record, kw_only=True):
    robot: str
    entry: TraceEntry


class TraceRemove(Record, kw_only=True):
    robot: str
    node: str


class ConstraintChange(Record, kw_only=True):
    """ΔB item: a new status for an existing constraint (e.g. verified-hard → expired)."""

    id: str
    status: ConstraintStatus
    reason: str = ""


class BlackboardDelta(Record, kw_only=True):
    """ΔB: task records, locks, robot traces and constraint updates."""

    tasks: tuple[TaskUpdate, ...] = ()
    locks_add: tuple[LockGrant, ...] = ()
    locks_release: tuple[LockRelease, ...] = ()
    trace_add: tuple[TraceAdd, ...] = ()
    trace_remove: tuple[TraceRemove, ...] = ()
    constraints_add: tuple[Constraint, ...] = ()
    constraints_change: tuple[ConstraintChange, ...] = ()


class TravelClaim(Record, kw_only=True):
    """What a coalition member asserts: the cells it will drive, E_trav, Δt_trav and its execution energy e_v."""

    robot: str
    path: tuple[int, ...]
    energy: float
    ticks: int
    exec_energy: float


class Proposal(Record, kw_only=True):
    """p = ⟨α, S, C, ΔF, ΔB, J⟩ plus identity (id, source), the version it was made against, and claims."""

    id: str
    kind: ProposalKind
    source: str
    version: int
    scope: tuple[str, ...] = ()
    coalition: tuple[str, ...] = ()
    delta_f: ForestDelta = ForestDelta()
    delta_b: BlackboardDelta = BlackboardDelta()
    cost: float = 0.0
    claims: tuple[TravelClaim, ...] = ()
    repair: str | None = None  # the repair scope this proposal answers, if any
    rationale: str = ""


def written_nodes(delta_f: ForestDelta, delta_b: BlackboardDelta) -> set[str]:
    """The nodes whose state (ΔF changes) or task record (ΔB tasks) the deltas write."""
    return {c.node for c in delta_f.changes} | {t.node for t in delta_b.tasks}


def nodes_of(p: Proposal) -> tuple[str, ...]:
    """The nodes a proposal is about, sorted: its scope S and the nodes it writes (`written_nodes`)."""
    return tuple(sorted(set(p.scope) | written_nodes(p.delta_f, p.delta_b)))


def delta_nodes(delta_f: ForestDelta, delta_b: BlackboardDelta) -> set[str]:
    """Every node any ΔF or ΔB item names: changes, inserts, new edges, task records, locks, trace entries."""
    nodes = written_nodes(delta_f, delta_b) | {n.id for n in delta_f.insert} | {e.node for e in delta_f.add_preds}
    nodes |= {g.node for g in delta_b.locks_add} | {r.node for r in delta_b.locks_release}
    nodes |= {t.entry.node for t in delta_b.trace_add} | {t.node for t in delta_b.trace_remove}
    return nodes


PREDICATES = ("dep", "cap", "eng", "temp", "res", "bd")


class Check(Record, kw_only=True):
    """One predicate's result and its reason."""

    predicate: str
    ok: bool
    reason: str = ""


class Verdict(Record, kw_only=True):
    """Ω(p, F, B, G): the conjunction, with one entry per predicate."""

    proposal: str
    ok: bool
    checks: tuple[Check, ...]

    def failed(self) -> tuple[str, ...]:
        return tuple(c.predicate for c in self.checks if not c.ok)


def assignment(
    *,
    pid: str,
    source: str,
    version: int,
    node: str,
    coalition: tuple[str, ...],
    claims: tuple[TravelClaim, ...],
    start: int,
    end: int,
    resources: tuple[str, ...] = (),
    cost: float = 0.0,
    scope: tuple[str, ...] | None = None,
    repair: str | None = None,
    rationale: str = "",
) -> Proposal:
    """A consistent ASSIGN proposal: ΔF = COMMIT node; ΔB = the task record, one lock per resource over
    [start, end), and one trace entry per member (its claimed path, E_trav + e_v as its pending energy)."""
    by_robot = {c.robot: c for c in claims}
    traces = []
    for rid in coalition:
        claim = by_robot.get(rid)
        energy = claim.energy + claim.exec_energy if claim is not None else 0.0
        path = claim.path if claim is not None else ()
        traces.append(TraceAdd(robot=rid, entry=TraceEntry(node=node, start=start, end=end, energy=energy, path=path)))
    return Proposal(
        id=pid,
        kind=ProposalKind.ASSIGN,
        source=source,
        version=version,
        scope=(node,) if scope is None else scope,
        coalition=coalition,
        delta_f=ForestDelta(changes=(NodeChange(node=node, trigger=Trigger.COMMIT),)),
        delta_b=BlackboardDelta(
            tasks=(TaskUpdate(node=node, owner=coalition, reservation=resources, start=start, end=end),),
            locks_add=tuple(
                LockGrant(resource=r, node=node, holders=coalition, start=start, end=end) for r in resources
            ),
            trace_add=tuple(traces),
        ),
        cost=cost,
        claims=claims,
        repair=repair,
        rationale=rationale,
    )
