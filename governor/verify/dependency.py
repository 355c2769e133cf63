"""Ω_dep, dependency and structure (appendix table): the proposal is new (idempotency) and made against the open
epoch (version fence); its inserted nodes and new edges reference live nodes and close no precedence cycle; a new
unfinished predecessor never lands under work that has started; ΔF's triggers are legal proposal triggers in
order; a committed node is on the executable frontier (Eq. 4) under the simulated ΔF; an assignment commits
exactly one node.

Stale fence: a proposal made against version < state.clock.epoch_version (before the open epoch began) or > state.version
(a future it cannot have seen) fails; a proposal id already in state.books.committed fails."""

from __future__ import annotations

from governor.model import ACTIVE, NodeState
from governor.proposals import ProposalKind
from governor.verify.context import Ctx

_DEAD_DEP = frozenset({NodeState.FROZEN, NodeState.ABANDONED})


def check(c: Ctx) -> str | None:
    """Ω_dep: idempotency, version fence, frontier, legal triggers, acyclic references to live nodes."""
    p, s = c.p, c.s
    if p.id in s.books.committed:
        return f"proposal {p.id} is already committed (v{s.books.committed[p.id]})"
    if not isinstance(p.version, int) or isinstance(p.version, bool):
        return "version is not an integer"
    if p.version < s.clock.epoch_version:
        return f"stale: made at v{p.version}, the open epoch began at v{s.clock.epoch_version}"
    if p.version > s.version:
        return f"made at future version v{p.version} (state is v{s.version})"
    if c.dup_insert:
        return f"inserted node {c.dup_insert[0]} repeats"
    for sp in p.delta_f.insert:
        if sp.id in s.forest.nodes:
            return f"inserted node {sp.id} already exists"
    seen: set[str] = set()
    for sp in p.delta_f.insert:
        if sp.parent is not None:
            parent = s.forest.nodes.get(sp.parent)
            if parent is None and sp.parent not in seen:
                return f"inserted node {sp.id}: unknown parent {sp.parent}"
            executable = parent.executable if parent is not None else c.inserted[sp.parent].executable
            if executable:
                return f"inserted node {sp.id}: parent {sp.parent} is executable"
        seen.add(sp.id)
        for pr in sp.preds:
            why = _dead_pred(c, sp.id, pr)
            if why:
                return why
    for e in p.delta_f.add_preds:
        if not c.exists(e.node):
            return f"new edge into unknown node {e.node}"
        why = _dead_pred(c, e.node, e.pred)
        if why:
            return why
        if c.state_of(e.pred) is not NodeState.COMPLETED and _has_started_work(c, e.node):
            return f"new predecessor {e.pred} of {e.node} is not completed but {e.node} has started work"
    if p.delta_f.insert or p.delta_f.add_preds:
        why = _cycle(c)
        if why:
            return why
    if c.dep_reason is not None:
        return c.dep_reason
    if p.kind is ProposalKind.ASSIGN and len(c.commits) != 1:
        return f"an assignment commits exactly one node ({len(c.commits)} here)"
    return None


def _dead_pred(c: Ctx, nid: str, pred: str) -> str | None:
    st = c.state_of(pred)
    if st is None:
        return f"{nid}: unknown predecessor {pred}"
    if st in _DEAD_DEP:
        return f"{nid} would depend on {st.value} node {pred}"
    return None


def _has_started_work(c: Ctx, nid: str) -> bool:
    """True if `nid` or a descendant is committed, running or completed (bounded by the subtree)."""
    stack, seen = [nid], 0
    while stack and seen <= len(c.s.forest.nodes):
        cur = stack.pop()
        seen += 1
        st = c.state_of(cur)
        if st in ACTIVE or st is NodeState.COMPLETED:
            return True
        node = c.s.forest.nodes.get(cur)
        if node is not None:
            stack.extend(node.children)
    return False


def _cycle(c: Ctx) -> str | None:
    """A new edge a → b closes a cycle iff b already reaches a: walk backwards (preds, parent) from a."""
    edges: list[tuple[str, str]] = [(e.pred, e.node) for e in c.p.delta_f.add_preds]
    for sp in c.p.delta_f.insert:
        edges.extend((pr, sp.id) for pr in sp.preds)
        if sp.parent is not None:
            edges.append((sp.parent, sp.id))
    limit = len(c.s.forest.nodes) + len(c.inserted) + 1
    for a, b in edges:
        if a == b:
            return f"edge {a} -> {b} is a self-loop"
        stack, seen = [a], {a}
        while stack:
            cur = stack.pop()
            if cur == b:
                return f"edge {a} -> {b} closes a precedence cycle"
            parent = c.parent_of(cur)
            for nxt in c.preds_of(cur) + ((parent,) if parent is not None else ()):
                if nxt not in seen and len(seen) <= limit:
                    seen.add(nxt)
                    stack.append(nxt)
    return None
