"""The auditor's own structural judgements on the ledger forest (replay.auditor.auditor): the protected facts a repair must
not rewrite, its own bounded repair scope of a disturbance, and which executable nodes were left unreachable. It
uses the ledger's recorded facts and scenario truth only, never the governor's ECT or scope code."""

from __future__ import annotations

from collections.abc import Iterable

from governor.model import Node, NodeState
from governor.state.state import State
from replay.auditor.truth import Truth

_DEAD = frozenset({NodeState.FAILED, NodeState.BLOCKED, NodeState.ABANDONED})
_HOLDING = frozenset({NodeState.BLOCKED, NodeState.ABANDONED})
_PROTECTED = frozenset({NodeState.COMPLETED, NodeState.COMMITTED, NodeState.RUNNING})
_ACTIVE = frozenset({NodeState.COMMITTED, NodeState.RUNNING})


def protected_view(state: State, only: set[str] | None = None) -> dict[str, tuple[object, ...]]:
    """Per node holding protected state (completed / committed / running, a lock or a trace entry): the facts a
    repair must not rewrite outside its scope."""
    locks: dict[str, list[tuple[str, int, int, tuple[str, ...]]]] = {}
    for res, held in state.board.locks.items():
        for lk in held:
            locks.setdefault(lk.node, []).append((res, lk.start, lk.end, lk.holders))
    traces: dict[str, list[tuple[str, int, int, tuple[int, ...]]]] = {}
    for rid, robot in state.board.robots.items():
        for x in robot.trace:
            traces.setdefault(x.node, []).append((rid, x.start, x.end, x.path))
    out: dict[str, tuple[object, ...]] = {}
    for nid, node in state.forest.nodes.items():
        if only is not None and nid not in only:
            continue
        if only is None and node.state not in _PROTECTED and nid not in locks and nid not in traces:
            continue
        task = state.board.tasks.get(nid)
        rec = (task.owner, task.reservation, task.start, task.end) if task is not None else None
        out[nid] = (node.state, node.preds, rec, tuple(sorted(locks.get(nid, ()))),
                    tuple(sorted(traces.get(nid, ()))))
    return out


def resources_of(state: State, truth: Truth, nid: str) -> set[str]:
    node = state.forest.nodes[nid]
    res = set(node.attrs.resources) if node.attrs is not None else set()
    task = state.board.tasks.get(nid)
    if task is not None:
        res.update(task.reservation)
    true_task = truth.forest.get(nid)
    if true_task is not None:
        res.update(true_task.resources)
    res.update(r for r, held in state.board.locks.items() if any(lk.node == nid for lk in held))
    return res


def own_scope(state: State, disturbed: Iterable[str], truth: Truth) -> frozenset[str]:
    """The auditor's bounded repair scope on the ledger forest at this version: disturbed nodes, their subtrees,
    precedence-downstream nodes (a pred on an ancestor counts), and active nodes sharing a resource, to a
    fixpoint."""
    nodes: dict[str, Node] = state.forest.nodes
    succ: dict[str, list[str]] = {}
    for n in nodes.values():
        for p in n.preds:
            succ.setdefault(p, []).append(n.id)
    active = [n.id for n in nodes.values() if n.state in _ACTIVE]
    active_res = {nid: resources_of(state, truth, nid) for nid in active}
    scope: set[str] = set()
    work = [d for d in disturbed if d in nodes]
    while work:
        nid = work.pop()
        if nid in scope:
            continue
        scope.add(nid)
        work.extend(nodes[nid].children)
        cur: str | None = nid
        while cur is not None:
            work.extend(succ.get(cur, ()))
            cur = nodes[cur].parent
        mine = resources_of(state, truth, nid)
        if mine:
            work.extend(a for a in active if a not in scope and active_res[a] & mine)
    return frozenset(scope)


def abandoned_nodes(state: State, truth: Truth) -> tuple[list[str], list[str]]:
    """(abandoned, never grounded) executable nodes of the final forest, sorted."""
    nodes = state.forest.nodes
    memo: dict[str, bool] = {}

    def dead(nid: str) -> bool:
        n = nodes.get(nid)
        return n is not None and n.state in _DEAD

    def held(nid: str) -> bool:
        cur = truth.forest[nid].parent if nid in truth.forest else None
        while cur is not None:
            n = nodes.get(cur)
            if n is not None and n.state in _HOLDING:
                return True
            cur = truth.forest[cur].parent if cur in truth.forest else None
        return False

    def unreachable(nid: str) -> bool:
        hit = memo.get(nid)
        if hit is None:
            memo[nid] = False  # the truth forest is a DAG; this only guards against a malformed one
            hit = dead(nid) or held(nid) or any(unreachable(p) for p in sorted(truth.required(nid)))
            memo[nid] = hit
        return hit

    abandoned, never = [], []
    for nid in truth.executable:
        n = nodes.get(nid)
        if n is not None and n.state is NodeState.COMPLETED:
            continue
        if n is None or (n.executable and n.attrs is None):
            never.append(nid)
        elif unreachable(nid):
            abandoned.append(nid)
    return abandoned, never
