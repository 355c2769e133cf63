"""The forest's transitions in the fold: a node trigger with its derived effects, an insertion, a commit's ΔF.

Derived transitions happen inside the event that causes them, deterministically: an executable node becomes ready
when it is grounded and every predecessor (its own and its ancestors') is completed; a composite closes when all
its children are completed; a composite that is blocked, frozen or abandoned takes readiness from every node below
it (and gives it back when it resumes); a node leaving an active state releases its locks and its entries in robot
traces. Readiness is recomputed only where it can change: after a completion, over the successors of what
completed (from an index the forest draft keeps for the life of the Draft); after an insertion, over the new
nodes; after new precedence edges, over the whole forest."""

from __future__ import annotations

from collections.abc import Iterable

import msgspec

from governor.errors import NotApplicable
from governor.fold.board_delta import release_locks
from governor.fold.draft import Draft
from governor.model import ACTIVE, Node, NodeSpec, NodeState, Trigger, is_diagnostic, next_state
from governor.proposals import ForestDelta
from governor.state.blackboard import TaskRecord
from governor.state.forest import Nodes, Readiness

replace = msgspec.structs.replace


def trigger(d: Draft, node_id: str, trig: Trigger, kind: str, reason: str = "") -> None:
    """Apply a node trigger through the transition table, with its derived effects."""
    node = d.node(node_id, kind)
    if trig is Trigger.CLOSE and node.executable:
        raise NotApplicable(kind, f"node {node_id!r} is executable; only composites close")
    if trig is Trigger.COMMIT and not node.executable:
        raise NotApplicable(kind, f"node {node_id!r} is a composite; only executable nodes are committed")
    new = next_state(node_id, node.state, trig)
    d.forest.nodes()[node_id] = replace(node, state=new)
    if node.state in ACTIVE and new not in ACTIVE:
        _release(d, node_id, clear_owner=new is not NodeState.COMPLETED, reason=reason,
                 failed=new is NodeState.FAILED)
    if new is NodeState.COMPLETED:
        if not is_diagnostic(node_id):  # a survey or a scout done is a means, not mission progress
            d.books.part().progress_epoch = d.state.clock.epoch
        _after_completion(d, node)
    elif new in (NodeState.OPEN, NodeState.READY) or not node.executable:
        refresh_ready(d)  # a composite halting or resuming takes or gives readiness to its subtree


def _release(d: Draft, node_id: str, clear_owner: bool, reason: str, failed: bool = False) -> None:
    task = d.state.board.tasks.get(node_id)
    owners = task.owner if task else ()
    release_locks(d, node_id)
    for rid in owners:
        robot = d.state.board.robots.get(rid)
        if robot is not None and any(e.node == node_id for e in robot.trace):
            d.board.robots()[rid] = replace(robot, trace=tuple(e for e in robot.trace if e.node != node_id))
    if task is not None and clear_owner:
        diag = task.diagnostics + ((reason,) if reason else ())
        d.board.tasks()[node_id] = replace(
            task, owner=(), reservation=(), start=None, end=None, diagnostics=diag, proposal=None,
            failed_by=owners if failed else task.failed_by,
        )


def _after_completion(d: Draft, node: Node) -> None:
    task = d.state.board.tasks.get(node.id)
    if task is not None:
        d.board.tasks()[node.id] = replace(task, progress=1.0)
    parent = node.parent
    nodes = d.state.forest.nodes
    done = {node.id}
    while parent is not None:
        p = nodes[parent]
        if p.state is not NodeState.OPEN or not all(
            nodes[c].state is NodeState.COMPLETED for c in p.children
        ):
            break
        d.forest.nodes()[parent] = replace(p, state=NodeState.COMPLETED)
        done.add(parent)
        parent = p.parent
    _refresh_after(d, done)


def _refresh_after(d: Draft, done: set[str]) -> None:
    """refresh_ready after the nodes `done` completed: only their successors (and the subtrees of successor
    composites) can gain readiness, and nothing loses it, so only those are refreshed."""
    succ = _successors(d, done)
    if not succ:
        return
    nodes = d.state.forest.nodes
    ids: list[str] = []
    for n in succ:
        if n.executable:
            ids.append(n.id)
            continue
        stack = list(n.children)
        while stack:
            below = nodes[stack.pop()]
            ids.append(below.id)
            stack.extend(below.children)
    refresh_ready(d, [nodes[i] for i in dict.fromkeys(ids)])


def _successors(d: Draft, done: set[str]) -> list[Node]:
    """The nodes with a precedence predecessor in `done`, from the successor index: carried from the folded state
    the draft started from, else built on first use (and kept on the nodes dict for the next draft)."""
    nodes = d.state.forest.nodes
    index = d.forest.succ
    if index is None:
        index = d.forest.succ = {}
        for n in nodes.values():
            for p in n.preds:
                index.setdefault(p, []).append(n.id)
        if isinstance(nodes, Nodes):
            nodes.succ = index
        # an index left on the source's nodes is shared with them: an edge this draft adds copies it first
        d.forest.own_succ = nodes is not d.forest.source_nodes
    return [nodes[i] for i in dict.fromkeys(i for x in done for i in index.get(x, ()))]


def _add_successor(d: Draft, wn: Nodes, pred: str, node_id: str) -> None:
    """Record the precedence edge pred -> node of the working nodes `wn` in the successor index (if it is built):
    a shared index is copied first, and a list is replaced, never extended in place."""
    index = d.forest.succ
    if index is not None:
        if not d.forest.own_succ:
            index = d.forest.succ = dict(index)
            d.forest.own_succ = True
        index[pred] = [*index.get(pred, ()), node_id]
    wn.succ = index  # None when not built: whatever index another draft left on `wn` misses this edge


def refresh_ready(d: Draft, only: Iterable[Node] | None = None) -> None:
    """Move open, grounded executable nodes whose predecessors are done to ready (and back, if not); `only`
    restricts the pass to the given nodes. One pass, linear in nodes + precedence edges (forest.Readiness)."""
    nodes = d.state.forest.nodes
    query = Readiness(nodes)
    open_, ready = NodeState.OPEN, NodeState.READY
    changes: list[Node] = []
    for node in nodes.values() if only is None else only:
        st = node.state
        if (st is not open_ and st is not ready) or not node.executable:
            continue
        if node.attrs is not None and query.ready(node):
            if st is open_:
                changes.append(replace(node, state=ready))
        elif st is ready:
            changes.append(replace(node, state=open_))
    if changes:
        wn = d.forest.nodes()
        for n in changes:
            wn[n.id] = n


def insert(d: Draft, specs: Iterable[NodeSpec], kind: str, under: str | None = None) -> None:
    """Insert new nodes (an expansion, a diagnostic branch, rework) below existing or new parents."""
    wn = d.forest.nodes()
    specs = tuple(specs)
    new_ids = [sp.id for sp in specs]
    if len(set(new_ids)) != len(new_ids):
        raise NotApplicable(kind, "inserted node ids repeat")
    for sp in specs:
        _insert_one(d, wn, sp, kind, under)
    for sp in specs:
        for pred in sp.preds:
            if pred not in wn:
                raise NotApplicable(kind, f"node {sp.id!r}: unknown predecessor {pred!r}")
            _add_successor(d, wn, pred, sp.id)
    # No existing node can name a new one as predecessor or parent, so a new cycle lies among the new nodes.
    check_acyclic({i: wn[i] for i in new_ids}, kind)
    refresh_ready(d, [wn[i] for i in new_ids])  # inserting changes no existing node's readiness


def _insert_one(d: Draft, wn: dict[str, Node], sp: NodeSpec, kind: str, under: str | None) -> None:
    """One new open node under its parent (or as a new root), with a task record if it is executable."""
    if sp.id in wn:
        raise NotApplicable(kind, f"node {sp.id!r} already exists")
    parent = sp.parent
    if parent is None and under is not None:
        raise NotApplicable(kind, f"expansion node {sp.id!r} must have a parent")
    wn[sp.id] = Node(
        id=sp.id,
        parent=parent,
        tree=sp.tree,
        executable=sp.executable,
        preds=sp.preds,
        contract=sp.contract,
        attrs=sp.attrs,
        expandable=sp.expandable,
        state=NodeState.OPEN,
    )
    if parent is None:
        forest = d.forest.part()
        forest.roots = forest.roots + (sp.id,)
    else:
        if parent not in wn:
            raise NotApplicable(kind, f"node {sp.id!r}: unknown parent {parent!r}")
        p = wn[parent]
        if p.executable:
            raise NotApplicable(kind, f"node {sp.id!r}: parent {parent!r} is executable")
        wn[parent] = replace(p, children=p.children + (sp.id,))
    if sp.executable:
        d.board.tasks()[sp.id] = TaskRecord(node=sp.id)


def check_acyclic(nodes: dict[str, Node], kind: str) -> None:
    """Precedence plus decomposition must stay a DAG (Kahn's algorithm over sorted ids; edges from nodes outside
    `nodes` are ignored, so a subgraph can be checked on its own)."""
    indeg: dict[str, int] = dict.fromkeys(nodes, 0)
    out: dict[str, list[str]] = {n: [] for n in nodes}
    for n in nodes.values():
        for p in n.preds:
            if p in out:
                out[p].append(n.id)
                indeg[n.id] += 1
        if n.parent is not None and n.parent in out:
            out[n.parent].append(n.id)
            indeg[n.id] += 1
    stack = sorted(n for n, d in indeg.items() if d == 0)
    seen = 0
    while stack:
        nid = stack.pop()
        seen += 1
        for m in out[nid]:
            indeg[m] -= 1
            if indeg[m] == 0:
                stack.append(m)
    if seen != len(nodes):
        raise NotApplicable(kind, "precedence edges form a cycle")


def apply_forest_delta(d: Draft, delta: ForestDelta, kind: str, again: frozenset[str] = frozenset()) -> None:
    """Insert, add edges, fire each change (a COMMIT of a node in `again` is not fired: it is already active)."""
    if delta.insert:
        insert(d, delta.insert, kind)
    if delta.add_preds:
        wn = d.forest.nodes()
        for edge in delta.add_preds:
            node = d.node(edge.node, kind)
            d.node(edge.pred, kind)
            if edge.pred not in node.preds:
                wn[edge.node] = replace(node, preds=node.preds + (edge.pred,))
                _add_successor(d, wn, edge.pred, edge.node)
        check_acyclic(wn, kind)
        refresh_ready(d)
    for ch in delta.changes:
        if not (ch.node in again and ch.trigger is Trigger.COMMIT):
            trigger(d, ch.node, ch.trigger, kind)
