"""Ω_eng, energy feasibility (appendix table): per member, a travel claim that is not optimistic against the
belief map, and E_trav + e_v^(r) + pending + reserve ≤ E_r(t).

The verifier recomputes E_trav and Δt_trav on beliefs (`Ctx.estimate`); a claim below the estimate by more than
REL_TOL (relative, plus ABS_TOL) is optimistic, and the larger of claim and estimate is what the member is charged.
e_v^(r) = max(claimed exec energy, θ_v.e): every member is charged the node's full execution energy. The member's new
trace entry must record at least E_trav + e_v^(r) as its pending energy, and its path must start where the member
will be (the site of its last surviving entry, or its believed cell) and end at the node's site."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from governor.derive.beliefs import belief_map, cell_in
from governor.model import Node
from governor.state.state import RobotRecord
from governor.verify.context import ABS_TOL, REL_TOL, Ctx, bad_number


def check(c: Ctx) -> str | None:
    """Ω_eng: per member, a non-optimistic travel claim and E_trav + e_v + pending + reserve ≤ E_r(t)."""
    if c.dup_traces:
        return f"robot {c.dup_traces[0]} gets two trace entries"
    if c.dup_claims:
        return f"robot {c.dup_claims[0]} has two travel claims"
    why = _owners_have_entries(c) or (_removals_leave_no_owner(c) if c.p.delta_b.trace_remove else None)
    if why:
        return why
    for rid, add in c.trace_adds.items():
        why = _member(c, rid, add.entry)
        if why:
            return why
    return None


def _owners_have_entries(c: Ctx) -> str | None:
    """Every owner in a task update gets a new trace entry or keeps its committed one for the same interval."""
    s = c.s
    for u in c.p.delta_b.tasks:
        if not u.owner:
            continue
        for rid in u.owner:
            if rid in c.trace_adds:
                continue
            robot = s.board.robots.get(rid)
            kept = robot is not None and any(
                e.node == u.node and e.start == u.start and e.end == u.end and (rid, u.node) not in c.trace_removed
                for e in robot.trace
            )
            if not kept:
                return f"no trace entry for {rid} on {u.node}"
    return None


def _removals_leave_no_owner(c: Ctx) -> str | None:
    """A trace entry removed from active work takes its robot out of the owners too."""
    s = c.s
    for t in c.p.delta_b.trace_remove:
        if t.robot in c.trace_adds or not c.active_after(t.node) or t.node in c.released:
            continue
        u = c.tasks.get(t.node)
        task = s.board.tasks.get(t.node)
        owners = u.owner if u is not None else (task.owner if task is not None else ())
        if t.robot in owners:
            return f"{t.robot} would own active {t.node} without a trace entry"
    return None


def _member(c: Ctx, rid: str, entry: Any) -> str | None:
    """One member's new trace entry: well-formed, matching its claim, with usable numbers, and affordable."""
    s = c.s
    robot = s.board.robots.get(rid)
    if robot is None:
        return f"trace entry for unknown robot {rid}"
    u = c.tasks.get(entry.node)
    if u is None or rid not in u.owner:
        return f"trace entry of {rid} on {entry.node} has no task update naming it"
    node = s.forest.nodes.get(entry.node)
    if node is None or node.attrs is None:
        return f"{entry.node} is not grounded"
    if any(e.node == entry.node for e in robot.trace) and (rid, entry.node) not in c.trace_removed:
        return f"{rid} already has a trace entry for {entry.node}"
    claim = c.claims.get(rid)
    if claim is None:
        return f"no travel claim from {rid}"
    if claim.path != entry.path and tuple(claim.path) != tuple(entry.path):
        return f"{rid}'s trace path differs from its claim"
    ce, cx, ee = claim.energy, claim.exec_energy, entry.energy
    if not (
        type(ce) is float and type(cx) is float and type(ee) is float
        and 0.0 <= ce < math.inf and 0.0 <= cx < math.inf and 0.0 <= ee < math.inf
    ) and (bad_number(ce) or bad_number(cx) or bad_number(ee)):
        for label, x in (
            ("claimed energy", claim.energy),
            ("claimed exec energy", claim.exec_energy),
            ("trace energy", entry.energy),
        ):
            if bad_number(x):
                return f"{rid}: {label} {x!r} is not a finite non-negative number"
    if type(claim.ticks) is not int or claim.ticks < 0:
        return f"{rid}: claimed ticks {claim.ticks!r} is not a non-negative integer"
    if bad_number(robot.energy) or bad_number(robot.reserve):
        return f"{rid}: reported energy {robot.energy!r} / reserve {robot.reserve!r} is not usable"
    if s.belief.world is not None:
        why = _endpoints(c, rid, entry.node, claim.path)
        if why:
            return why
    return _affordable(c, rid, robot, node, claim, entry)


def _affordable(c: Ctx, rid: str, robot: RobotRecord, node: Node, claim: Any, entry: Any) -> str | None:
    """The claim is not optimistic and the entry plus pending work plus reserve fits the robot's energy."""
    try:
        est_e, est_t, used_e, _ = c.estimate(rid)
    except ValueError as exc:
        return str(exc)
    if claim.energy < est_e * (1 - REL_TOL) - ABS_TOL:
        return f"{rid} claims E_trav {claim.energy:.6g}, beliefs give {est_e:.6g}"
    if claim.ticks < est_t:
        return f"{rid} claims {claim.ticks} travel ticks, beliefs give {est_t}"
    assert node.attrs is not None
    e_v = max(float(claim.exec_energy), float(node.attrs.energy))
    if entry.energy < (used_e + e_v) * (1 - REL_TOL) - ABS_TOL:
        return f"{rid}'s trace entry records {entry.energy:.6g} J, travel + execution is {used_e + e_v:.6g}"
    rest = c.remaining_trace(rid, entry.node)
    pending = math.fsum([e.energy for e in rest]) if rest else 0.0
    need = entry.energy + pending + robot.reserve
    if not need <= robot.energy:
        return f"{rid} needs {need:.6g} (incl. reserve {robot.reserve:g}) but has {robot.energy:.6g}"
    return None


def _entry_order(e: Any) -> tuple[int, int, str]:
    return (e.end, e.start, e.node)


def _endpoints(c: Ctx, rid: str, nid: str, path: Sequence[int]) -> str | None:
    """The claimed path starts where the member will be and ends at the node's site cell."""
    s = c.s
    world = s.belief.world
    assert world is not None
    if not path:
        return f"{rid} claims an empty path"
    robot = s.board.robots[rid]
    rest = c.remaining_trace(rid, nid)
    last = max(rest, key=_entry_order) if rest else None
    try:
        bm = belief_map(world, c.cache)
        if last is not None:
            prev = s.forest.nodes.get(last.node)
            if prev is None or prev.attrs is None:
                return f"{rid}'s last trace entry {last.node} has no site"
            start = cell_in(bm, prev.attrs.x, prev.attrs.y)
        else:
            start = cell_in(bm, robot.x, robot.y)
        attrs = s.forest.nodes[nid].attrs
        assert attrs is not None
        goal = cell_in(bm, attrs.x, attrs.y)
    except ValueError as exc:
        return f"{rid} to {nid}: {exc}"
    if path[0] != start:
        where = "its believed cell" if last is None else f"the site of {last.node}"
        return f"{rid}'s path starts at cell {path[0]}, not at {where} (cell {start})"
    if path[-1] != goal:
        return f"{rid}'s path ends at cell {path[-1]}, not at the site of {nid} (cell {goal})"
    return None
