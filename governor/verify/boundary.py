"""Ω_bd, boundary and protection (appendix table): a proposal touches no completed node; a repair proposal stays
inside the recorded scope of its open repair, any other proposal inside its own declared scope and never releases
active work; no constraint is added twice and no protective or safety-critical constraint is weakened; nothing it
touches (nodes, robots, resources, zones, path cells) is under a live protective hold.

"Touched" means the nodes of ΔF's changes, the task updates, the granted locks and the new trace entries, plus,
for structural edits, the parents of inserted nodes, the targets of new edges and the nodes whose locks or trace
entries are removed (a lock or trace change is also a touch of its node); inserted nodes themselves are new."""

from __future__ import annotations

from collections.abc import KeysView, Sequence

from governor.model import ACTIVE, ConstraintStatus, NodeState, RepairStatus
from governor.verify.context import Ctx

_STRICT = frozenset({ConstraintStatus.VERIFIED_HARD, ConstraintStatus.PROTECTIVE})


def check(c: Ctx) -> str | None:
    """Ω_bd: completed work untouched, repairs stay in their scope, protected commitments and safety holds kept."""
    s = c.s
    df, db = c.p.delta_f, c.p.delta_b
    touched: set[str] = {ch.node for ch in df.changes}
    touched.update([u.node for u in db.tasks])
    touched.update([g.node for g in db.locks_add])
    touched.update([a.entry.node for a in db.trace_add])
    if df.insert or df.add_preds or db.locks_release or db.trace_remove:
        touched.update(sp.parent for sp in df.insert if sp.parent is not None)
        touched.update(e.node for e in df.add_preds)
        touched.update(r.node for r in db.locks_release)
        touched.update(t.node for t in db.trace_remove)
        touched -= set(c.inserted)
    nodes = s.forest.nodes
    done = [n for n in touched if n in nodes and nodes[n].state is NodeState.COMPLETED]
    if done:
        return f"touches completed node {min(done)}"
    for t in db.trace_remove:
        if t.robot not in s.board.robots:
            return f"trace removal for unknown robot {t.robot}"
    why = _scope(c, touched) or (_constraints(c) if db.constraints_add or db.constraints_change else None)
    return why or _holds(c, touched)


def _scope(c: Ctx, touched: set[str]) -> str | None:
    """A repair stays in its open repair's recorded scope; anything else in its own and releases no active work."""
    p, s, db = c.p, c.s, c.p.delta_b
    if p.repair is not None:
        rep = s.books.repairs.get(p.repair)
        if rep is None:
            return f"unknown repair {p.repair}"
        if rep.status is RepairStatus.BLOCKED or (rep.status is RepairStatus.REPAIRED and rep.epoch != s.clock.epoch):
            return f"repair {p.repair} is {rep.status}"
        outside = sorted(touched - set(rep.scope))
        if outside:
            return f"touches {outside[0]} outside repair {p.repair}'s scope"
        return None
    left = touched.difference(p.scope)
    if left:
        return f"touches {min(left)} outside its scope"
    if c.released or db.locks_release or db.trace_remove:
        for nid in sorted(c.released | {r.node for r in db.locks_release} | {t.node for t in db.trace_remove}):
            node = s.forest.nodes.get(nid)
            if node is not None and node.state in ACTIVE:
                return f"releases active commitment {nid} outside a repair"
    return None


def _constraints(c: Ctx) -> str | None:
    """New constraints are new; protective and safety-critical ones are never weakened."""
    s, db = c.s, c.p.delta_b
    seen: set[str] = set()
    for con in db.constraints_add:
        if con.id in s.board.constraints or con.id in seen:
            return f"constraint {con.id} already exists"
        seen.add(con.id)
    for ch in db.constraints_change:
        old = s.board.constraints.get(ch.id)
        if old is None:
            return f"unknown constraint {ch.id}"
        protected = old.status is ConstraintStatus.PROTECTIVE or old.safety_critical
        if protected and ch.status not in _STRICT:
            what = "safety-critical" if old.safety_critical else "protective"
            return f"may not weaken {what} constraint {ch.id} to {getattr(ch.status, 'value', ch.status)}"
    return None


def _holds(c: Ctx, touched: set[str]) -> str | None:
    """Nothing touched — node, robot, resource, zone — is under a live protective hold; then the path cells."""
    p, s, db, idx = c.p, c.s, c.p.delta_b, c.idx
    if idx.hold_nodes:
        for nid in sorted(touched | set(p.scope)):
            cid = idx.hold_nodes.get(nid)
            if cid:
                return f"{nid} is under protective hold {cid}"
    if idx.hold_robots:
        robots = set(p.coalition) | set(c.trace_adds) | {r for u in db.tasks for r in u.owner}
        for rid in sorted(robots):
            cid = idx.hold_robots.get(rid)
            if cid:
                return f"robot {rid} is under protective hold {cid}"
    if idx.hold_resources or idx.hold_zones:
        for g in db.locks_add:
            cid = idx.hold_resources.get(g.resource)
            spec = s.board.resources.get(g.resource)
            zone = spec.zone if spec is not None else None
            cid = cid or (idx.hold_zones.get(zone) if zone is not None else None)
            if cid:
                return f"resource {g.resource} is under protective hold {cid}"
    if idx.hold_zones:
        for nid in sorted(touched | set(p.scope)):
            node = s.forest.nodes.get(nid)
            for z in node.contract.zones if node is not None else ():
                if z in idx.hold_zones:
                    return f"{nid}'s zone {z} is under protective hold {idx.hold_zones[z]}"
    return _cells(c) if idx.hold_cells else None


def _cells(c: Ctx) -> str | None:
    """No new trace path or travel claim enters a cell of a live protective hold."""
    held = c.idx.hold_cells
    cells = held.keys()  # a path that names no held cell at all is passed over in one set test
    for rid in sorted(c.trace_adds):
        path = c.trace_adds[rid].entry.path
        if _clear(cells, path):
            continue
        for cell in path:
            cid = held.get(cell)
            if cid:
                return f"{rid}'s path enters cell {cell} of protective hold {cid}"
    for cl in c.p.claims:
        if _clear(cells, cl.path):
            continue
        for cell in cl.path:
            cid = held.get(cell)
            if cid:
                return f"{cl.robot}'s path enters cell {cell} of protective hold {cid}"
    return None


def _clear(cells: KeysView[int], path: Sequence[int]) -> bool:
    """True if `path` names none of `cells` (False on a cell that cannot be looked up: the loop then reports the
    first held cell before it, or fails on it, exactly as without this test)."""
    try:
        return cells.isdisjoint(path)
    except TypeError:
        return False
