"""Ω_temp, temporal feasibility (appendix table): every owned task update has a predicted interval [a, b) that
starts no earlier than now and its anchor, ends by its deadline, holds the members' travel plus the execution time
τ_v, keeps each member's trace ordered (append-only: a new action starts at or after the end of its last
surviving entry), and respects the verified-hard order and sync couplings of its node."""

from __future__ import annotations

from typing import Any

from governor.derive.cost import exec_ticks
from governor.model import Attributes, Constraint, Node, NodeState
from governor.verify.context import Ctx, interval_of, overlaps


def check(c: Ctx) -> str | None:
    """Ω_temp: anchors, now, travel + execution fit the interval, traces stay ordered, hard order/sync hold."""
    s = c.s
    for u in c.p.delta_b.tasks:
        if not u.owner:
            continue
        node = s.forest.nodes.get(u.node)
        attrs = node.attrs if node is not None else None
        if node is None or attrs is None:
            continue  # Ω_cap names it
        why = _task(c, u, node, attrs)
        if why:
            return why
    return None


def _task(c: Ctx, u: Any, node: Node, attrs: Attributes) -> str | None:
    """One owned task update against the clock, its anchor, travel + τ_v, its members' traces (each surviving entry
    ends by its start) and its hard couplings."""
    s = c.s
    a, b = u.start, u.end
    if not (type(a) is int and type(b) is int) and (
        not isinstance(a, int) or not isinstance(b, int) or isinstance(a, bool) or isinstance(b, bool)
    ):
        return f"{u.node} has no predicted interval"
    if a < s.clock.tick:
        return f"{u.node} starts at {a}, before now ({s.clock.tick})"
    if b <= a:
        return f"{u.node}'s interval [{a}, {b}) is empty"
    anchor = node.contract.anchor
    if anchor is not None:
        if a < anchor.earliest:
            return f"{u.node} starts at {a}, before its anchor {anchor.earliest}"
        if anchor.deadline is not None and b > anchor.deadline:
            return f"{u.node} ends at {b}, after its deadline {anchor.deadline}"
    travel_ticks = 0
    powers: list[float] = []
    for rid in u.owner:
        robot = s.board.robots[rid]
        powers.append(robot.power)
        add = c.trace_adds.get(rid)
        if add is None:
            continue
        if add.entry.start != a or add.entry.end != b:
            return f"{rid}'s trace interval differs from {u.node}'s [{a}, {b})"
        try:
            travel_ticks = max(travel_ticks, c.estimate(rid)[3])
        except (KeyError, ValueError) as exc:
            return f"{rid} to {u.node}: no usable travel estimate ({exc})"
        for e in c.remaining_trace(rid, u.node):
            if overlaps(a, b, e.start, e.end):
                return f"{u.node} [{a}, {b}) overlaps {rid}'s entry {e.node} [{e.start}, {e.end})"
            if e.end > a:
                return f"{u.node} starts before the end of {rid}'s last entry {e.node} ({e.end})"
    try:
        tau = exec_ticks(attrs.work, powers, c.tick_s)
    except ValueError as exc:
        return f"{u.node}: {exc}"
    if b - a < travel_ticks + tau:
        return f"{u.node} needs {travel_ticks} travel + {tau} work ticks, interval gives {b - a}"
    task = s.board.tasks.get(u.node)
    if task is not None and u.node not in c.commits and u.node not in c.released:
        for rid in task.owner:
            if rid not in u.owner and (rid, u.node) not in c.trace_removed:
                return f"{rid} leaves {u.node} but keeps its trace entry"
    for con in c.idx.hard_by_node.get(u.node, ()):
        why = _hard_temporal(c, con, u.node, a, b)
        if why:
            return why
    return None


def _hard_temporal(c: Ctx, con: Constraint, nid: str, a: int, b: int) -> str | None:
    nodes = con.scope.nodes
    if con.type == "order" and len(nodes) >= 2:
        first, second = nodes[0], nodes[1]
        if nid == second and c.state_of(first) is not NodeState.COMPLETED:
            iv = interval_of(c, first)
            if iv is None or iv[1] > a:
                return f"order {con.id}: {nid} must start after {first} ends"
        if nid == first:
            iv = interval_of(c, second)
            if c.state_of(second) is NodeState.COMPLETED or (iv is not None and b > iv[0]):
                return f"order {con.id}: {nid} must end before {second} starts"
    elif con.type == "sync":
        for other in nodes:
            if other == nid:
                continue
            iv = interval_of(c, other)
            if iv is not None and iv[0] != a:
                return f"sync {con.id}: {nid} must start with {other} at {iv[0]}"
    return None
