"""Bounded repair scoping, Eq. (12) of the paper (eq:affected_subforest), and the appendix's repair boundary:
where a bounded repair may write, and what it must leave alone.

Given disturbed nodes V^dist, the disturbed units are the ECT units whose subtree meets V^dist (`ECT.cover`: a node's
own unit, or every unit below a spine composite), U^aff is their hard closure (`hard_closure`: pre/flow downstream,
mutex/sync/spatial both ways, never soft), and F^aff is SubtreeClosure of the U^aff anchors together with any
disturbed spine composite (a branch-level disturbance puts the branch node itself in reach of the repair).

The boundary context C^bd names, as sorted typed ids, what the repair must treat as fixed:
- `done:v`   completed nodes inside F^aff, and completed predecessors outside it (of scope nodes or their
             ancestors): finished work is never rewritten, from either side of the boundary;
- `commit:v` protected active commitments: committed or running nodes outside F^aff;
- `lock:r/v` resource locks held by nodes outside F^aff;
- `anchor:v` temporal anchors: scope nodes with a contract anchor T_v, and active predecessors outside F^aff (fixed
             external segments whose end t_ext + τ_ext bounds an internal start);
- `down:v`   downstream interfaces: nodes outside F^aff with a predecessor inside it, or consuming a token
             produced inside it (the closure follows pre/flow downstream, so every unit below such a node is in
             scope already: what remains outside is a spine composite, whose own record the repair must keep);
- `hold:c`   safety-critical holds: every live protective constraint and every live safety-critical constraint
             (holds are few and never bypassed, so all of them are listed, not only those touching the scope);
- `safety:v` scope nodes whose contract is safety-critical;
- `unit:a`   hard-coupled protected boundary units: units outside U^aff with a hard edge into it (upstream of a
             pre/flow edge, since the closure does not follow those backwards).

Proposition 2 says a repair that writes only inside F^aff and its projected context leaves everything else
byte-identical. `outside_scope_bytes` is that "everything else" as canonical bytes (nodes, task records, locks,
constraints and robot trace entries not in scope), so the proposition is checked by comparing two byte strings.
A node is in scope when it or an ancestor is in F^aff, so nodes a repair inserts below a scope node count as in
scope. A constraint is in scope when it is neither protective nor safety-critical and every node it names is in
scope (a repair may expire a stale weak constraint on its own branch, never a hold)."""

from __future__ import annotations

from collections.abc import Iterable

import msgspec

from governor.codec import canonical
from governor.derive.ect import ECT, HARD_TYPES, hard_closure
from governor.errors import NotApplicable
from governor.model import ACTIVE, Constraint, ConstraintStatus, Node, NodeState
from governor.proposals import Verdict
from governor.state.state import Lock, RobotRecord, State, TaskRecord

_LIVE = (ConstraintStatus.PROTECTIVE, ConstraintStatus.VERIFIED_SOFT, ConstraintStatus.VERIFIED_HARD)
_CONTEXT = (*_LIVE, ConstraintStatus.CANDIDATE)


class RepairScope(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Repair scope at `version`: V^dist, U^dist, U^aff anchors, F^aff node ids and C^bd typed ids. The one scope
    type: bounded repair (`affected_scope`) and global repair (`global_scope`) both make one, the decision cycle
    records it as a RepairScoped event (folded into the state's RepairRecord), and repair sources read it."""

    version: int
    disturbed: tuple[str, ...]
    disturbed_units: tuple[str, ...]
    units: tuple[str, ...]
    scope: tuple[str, ...]
    boundary: tuple[str, ...]


class Projection(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """B^aff = Project(B_t, F^aff): the records a repair source may read and rewrite."""

    version: int
    nodes: dict[str, Node]
    tasks: dict[str, TaskRecord]
    robots: dict[str, RobotRecord]
    locks: tuple[Lock, ...]
    constraints: dict[str, Constraint]
    verifications: dict[str, Verdict]


def affected_scope(state: State, ect: ECT, disturbed: Iterable[str]) -> RepairScope:
    """U^aff, F^aff and C^bd for the disturbed nodes (Eq. 12); NotApplicable on an unknown node or a stale ECT."""
    if ect.version != state.version:
        raise NotApplicable(
            "repair-scope", f"ECT of version {ect.version} used on state version {state.version}"
        )
    nodes = state.forest.nodes
    dist = tuple(sorted(set(disturbed)))
    for v in dist:
        if v not in nodes:
            raise NotApplicable("repair-scope", f"unknown node {v!r}")
    seeds = sorted({a for v in dist for a in ect.cover(v)})
    units = hard_closure(ect, seeds)
    members = {u.anchor: u.nodes for u in ect.units}
    inside: set[str] = set()
    for a in units:
        inside.update(members[a])
    for v in dist:
        if v in ect.spine:
            stack = [v]
            while stack:
                m = stack.pop()
                inside.add(m)
                stack.extend(nodes[m].children)
    return RepairScope(
        version=state.version,
        disturbed=dist,
        disturbed_units=tuple(seeds),
        units=tuple(sorted(units)),
        scope=tuple(sorted(inside)),
        boundary=_boundary(state, ect, units, inside),
    )


def global_scope(state: State, ect: ECT, disturbed: Iterable[str]) -> RepairScope:
    """The scope of global repair (the ablation): every node that is not completed or frozen, no boundary. Its
    `units` lists those nodes too (a global replan treats each node as its own unit), and so does RepairScoped."""
    dist = tuple(sorted(set(disturbed)))
    nodes = tuple(sorted(n for n, v in state.forest.nodes.items() if v.state not in (NodeState.COMPLETED, NodeState.FROZEN)))
    seeds = tuple(sorted({a for v in dist for a in ect.cover(v)}))
    return RepairScope(version=state.version, disturbed=dist, disturbed_units=seeds, units=nodes, scope=nodes,
                       boundary=())


def _boundary(state: State, ect: ECT, units: frozenset[str], inside: set[str]) -> tuple[str, ...]:
    """C^bd as sorted typed ids."""
    nodes = state.forest.nodes
    out: set[str] = set()
    produced: set[str] = set()
    for v in inside:
        node = nodes[v]
        produced.update(node.contract.outputs)
        if node.state is NodeState.COMPLETED:
            out.add(f"done:{v}")
        if node.contract.anchor is not None:
            out.add(f"anchor:{v}")
        if node.contract.safety_critical:
            out.add(f"safety:{v}")
        cur: Node | None = node
        while cur is not None:
            for p in cur.preds:
                if p in inside:
                    continue
                st = nodes[p].state
                if st is NodeState.COMPLETED:
                    out.add(f"done:{p}")
                elif st in ACTIVE:
                    out.add(f"anchor:{p}")
            cur = nodes[cur.parent] if cur.parent is not None and cur.parent not in inside else None
    for node in nodes.values():
        v = node.id
        if v in inside:
            continue
        if node.state in ACTIVE:
            out.add(f"commit:{v}")
        if any(p in inside for p in node.preds) or not produced.isdisjoint(node.contract.preconditions):
            out.add(f"down:{v}")
    for r, held in state.board.locks.items():
        for lk in held:
            if lk.node not in inside:
                out.add(f"lock:{r}/{lk.node}")
    tick = state.clock.tick
    for c in state.board.constraints.values():
        live = c.status in _LIVE and (c.until is None or c.until > tick)
        if live and (c.status is ConstraintStatus.PROTECTIVE or c.safety_critical):
            out.add(f"hold:{c.id}")
    for e in ect.edges:
        if e.type in HARD_TYPES and e.b in units and e.a not in units:
            out.add(f"unit:{e.a}")
    return tuple(sorted(out))


def project(state: State, scope: RepairScope) -> Projection:
    """B^aff: scope nodes and task records, robots whose traces or ownership touch them, locks on them or on the
    resources they need, constraints naming them (or their zones, resources, robots), their verifier records."""
    inside = set(scope.scope)
    nodes = {v: state.forest.nodes[v] for v in scope.scope if v in state.forest.nodes}
    tasks = {v: state.board.tasks[v] for v in scope.scope if v in state.board.tasks}
    robots_hit = {o for t in tasks.values() for o in t.owner}
    for rid, robot in state.board.robots.items():
        if any(e.node in inside for e in robot.trace):
            robots_hit.add(rid)
    zones: set[str] = set()
    needs: set[str] = set()
    for node in nodes.values():
        zones.update(node.contract.zones)
        if node.attrs is not None:
            needs.update(node.attrs.resources)
    locks = sorted(
        (lk for r, held in state.board.locks.items() for lk in held if lk.node in inside or r in needs),
        key=lambda lk: (lk.resource, lk.start, lk.node),
    )
    constraints = {
        cid: c
        for cid, c in sorted(state.board.constraints.items())
        if c.status in _CONTEXT
        and (
            not inside.isdisjoint(c.scope.nodes)
            or not zones.isdisjoint(c.scope.zones)
            or not needs.isdisjoint(c.scope.resources)
            or not robots_hit.isdisjoint(c.scope.robots)
        )
    }
    return Projection(
        version=state.version,
        nodes=nodes,
        tasks=tasks,
        robots={r: state.board.robots[r] for r in sorted(robots_hit) if r in state.board.robots},
        locks=tuple(locks),
        constraints=constraints,
        verifications={v: state.board.verifications[v] for v in scope.scope if v in state.board.verifications},
    )


def in_scope(state: State, scope: RepairScope) -> frozenset[str]:
    """Node ids of `state` that are in scope: in F^aff or below a node of F^aff (so inserted nodes count)."""
    base = set(scope.scope)
    nodes = state.forest.nodes
    memo: dict[str, bool] = {}

    def hit(v: str) -> bool:
        known = memo.get(v)
        if known is None:
            node = nodes.get(v)
            known = v in base or (node is not None and node.parent is not None and hit(node.parent))
            memo[v] = known
        return known

    return frozenset(v for v in nodes if hit(v)) | base


def constraint_in_scope(c: Constraint, inside: frozenset[str]) -> bool:
    """A weak constraint on scope nodes only (holds and safety-critical constraints never are)."""
    return (
        c.status is not ConstraintStatus.PROTECTIVE
        and not c.safety_critical
        and bool(c.scope.nodes)
        and all(n in inside for n in c.scope.nodes)
    )


def outside_scope_bytes(state: State, scope: RepairScope) -> bytes:
    """Canonical bytes of every node, task record, lock, constraint and trace entry not in scope (Prop. 2)."""
    inside = in_scope(state, scope)
    outside = {
        "nodes": {v: n for v, n in state.forest.nodes.items() if v not in inside},
        "tasks": {v: t for v, t in state.board.tasks.items() if v not in inside},
        "locks": sorted(
            (lk for held in state.board.locks.values() for lk in held if lk.node not in inside),
            key=lambda lk: (lk.resource, lk.start, lk.node, lk.end, lk.holders),
        ),
        "constraints": {cid: c for cid, c in state.board.constraints.items() if not constraint_in_scope(c, inside)},
        "traces": {r: [e for e in robot.trace if e.node not in inside] for r, robot in state.board.robots.items()},
    }
    return canonical(outside)
