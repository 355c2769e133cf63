"""Ω_res, resource and spatial access (appendix table): every lock a proposal grants names a declared resource, a
committed node and holders from its coalition over a non-empty interval, and overlaps no other holder of a
non-shareable resource (Assumption 1: a lock holds until its holder is done, so an overrunning active holder keeps
it); no release strips a resource from active work that still needs it; every owned task reserves and is covered
by a lock on each resource θ_v.ρ names; verified-hard mutexes are respected; every claimed path is passable on the
belief map (known obstacles, keepouts, protective cells) and crosses no window of the declared site schedule that
is open at some tick from now to the entry's end (the same rule the baselines' coarse gate applies)."""

from __future__ import annotations

from typing import Any

from governor.model import ACTIVE, site_notice, window_open
from governor.proposals import LockGrant
from governor.state.state import State
from governor.verify.context import Ctx, interval_of, overlaps


def check(c: Ctx) -> str | None:
    """Ω_res: required resources reserved and locked over the interval, no overlap on a non-shareable resource,
    verified-hard mutexes respected, every claimed path passable (spatial access)."""
    grants: dict[tuple[str, str], LockGrant] = {}
    coalition = set(c.p.coalition)
    for g in c.p.delta_b.locks_add:
        why = _grant(c, g, grants, coalition)
        if why:
            return why
    if c.p.delta_b.locks_release:
        why = _releases(c, grants)
        if why:
            return why
    s = c.s
    for u in c.p.delta_b.tasks:
        if not u.owner:
            continue
        node = s.forest.nodes.get(u.node)
        attrs = node.attrs if node is not None else None
        if attrs is None:
            continue  # Ω_cap names it
        for r in attrs.resources:
            if r not in s.board.resources:
                return f"{u.node} needs unknown resource {r}"
            if r not in u.reservation:
                return f"{u.node} does not reserve {r}"
            g = grants.get((r, u.node))
            if g is None:
                held = [
                    lk
                    for lk in s.board.locks.get(r, ())
                    if lk.node == u.node and lk.start <= (u.start or 0) and lk.end >= (u.end or 0)
                ]
                if not held or u.node in c.lock_nodes_released or (r, u.node) in c.locks_released:
                    return f"{u.node} has no lock on {r}"
            elif not (g.start <= (u.start or 0) and g.end >= (u.end or 0)):
                return f"lock on {r} [{g.start}, {g.end}) does not cover {u.node}'s interval"
        why = _mutex(c, u) if c.idx.hard_by_node else None
        if why:
            return why
    for rid, add in c.trace_adds.items():
        if s.belief.world is None:
            continue
        reason, _, _ = c.travel(add.entry.path)
        if reason is None:
            reason = _declared_window(s, add.entry.path, add.entry.end)
        if reason is not None:
            return f"{rid}'s path to {add.entry.node}: {reason}"
    return None


def _declared_window(s: State, path: tuple[int, ...], end: int) -> str | None:
    """A window of the declared site schedule that is open at some tick from now to the entry's end and covers a
    cell of the path. Such a window is admitted as a hard keepout only when it opens (so the belief map does not
    forbid it yet), but it is mission specification: a robot set off now may still be on the path when it opens."""
    if not path:
        return None
    cells = set(path)
    for cid in sorted(s.board.constraints):
        con = s.board.constraints[cid]
        if site_notice(con) and window_open(con, s.clock.tick, max(s.clock.tick, end)) and not cells.isdisjoint(con.scope.cells):
            return f"crosses declared site window {cid} (open from tick {con.since} to {con.until})"
    return None


def _grant(c: Ctx, g: LockGrant, grants: dict[tuple[str, str], LockGrant], coalition: set[str]) -> str | None:
    """One granted lock is well-formed and clashes with no held lock nor an earlier grant (added to `grants`)."""
    s = c.s
    key = (g.resource, g.node)
    if key in grants:
        return f"lock on {g.resource} for {g.node} is granted twice"
    grants[key] = g
    spec = s.board.resources.get(g.resource)
    if spec is None:
        return f"unknown resource {g.resource}"
    if not c.exists(g.node):
        return f"lock for unknown node {g.node}"
    if not c.active_after(g.node):
        return f"lock on {g.resource} for {g.node}, which is not committed"
    if not isinstance(g.start, int) or not isinstance(g.end, int) or g.start >= g.end:
        return f"lock on {g.resource} has an empty interval [{g.start}, {g.end})"
    if not g.holders or not set(g.holders) <= coalition:
        return f"lock on {g.resource} names holders outside the coalition"
    if spec.shareable:
        return None
    for lk in s.board.locks.get(g.resource, ()):
        if (g.resource, lk.node) in c.locks_released or lk.node in c.lock_nodes_released:
            continue
        holder = s.forest.nodes.get(lk.node)
        if holder is not None and holder.state in ACTIVE:
            # Assumption 1: a lock holds until its holder is done — an overrunning holder keeps it
            return f"{g.resource} is locked by {lk.node} (predicted [{lk.start}, {lk.end}), held until done)"
        if overlaps(g.start, g.end, lk.start, lk.end):
            return f"{g.resource} is locked by {lk.node} over [{lk.start}, {lk.end})"
    for (r2, n2), g2 in grants.items():
        if r2 == g.resource and n2 != g.node and overlaps(g.start, g.end, g2.start, g2.end):
            return f"{g.resource} is granted to both {n2} and {g.node}"
    return None


def _releases(c: Ctx, grants: dict[tuple[str, str], LockGrant]) -> str | None:
    """No release takes a resource from active work that still needs it (unless it is granted again)."""
    s = c.s
    for rel in c.p.delta_b.locks_release:
        if rel.node in c.tasks or not c.active_after(rel.node):
            continue
        node = s.forest.nodes.get(rel.node)
        needs = node.attrs.resources if node is not None and node.attrs is not None else ()
        for r in needs:
            if (rel.resource == "*" or rel.resource == r) and (r, rel.node) not in grants:
                return f"releases {r} from active {rel.node}, which still needs it"
    return None


def _mutex(c: Ctx, u: Any) -> str | None:
    """The task's interval overlaps no other node of a verified-hard mutex it belongs to."""
    for con in c.idx.hard_by_node.get(u.node, ()):
        if con.type != "mutex" or u.start is None or u.end is None:
            continue
        for other in con.scope.nodes:
            iv = interval_of(c, other) if other != u.node else None
            if iv is not None and overlaps(u.start, u.end, iv[0], iv[1]):
                return f"mutex {con.id}: {u.node} overlaps {other} [{iv[0]}, {iv[1]})"
    return None
