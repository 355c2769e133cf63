"""The task forest's two structural questions, asked in one place: is a node's precedence satisfied, and is it held
by an ancestor.

Pred(v, t) holds when every precedence predecessor of v *and of every ancestor of v* is completed: a composite's
predecessors gate its whole subtree. An ancestor that is blocked, frozen or abandoned (`HALTED`) holds every node
below it. `evolve` keeps χ_v = ready consistent with both, the frontier (Eq. 4) re-checks them against any state,
and Ω_dep asks them under the simulated ΔF of a proposal.

Three entry points, one definition:

- `Readiness(nodes, held).ready(node)` answers over a plain forest dict, memoising each ancestor's verdict ("not
  halted, not in `held`, predecessors completed") for the life of the object, so one pass over the forest costs
  O(nodes + precedence edges). Build one per pass over one `nodes` dict and throw it away; `held` lets the frontier
  fold its protective holds on ancestors into the same memo (evolve passes none).
- `preds_done(nodes, node)` is Pred(v, t) alone, without the ancestor hold (a survey asks it of ungrounded work);
- `blocker(nid, view, limit)` walks the same chain through a `ForestView` (`state_of`, `preds_of`, `parent_of`),
  so a caller with an overlay (the verifier's simulated ΔF, inserted nodes, new edges) gets the same answer and the
  first reason it fails: a predecessor of v or of an ancestor that is not completed, or a halted ancestor.

A proposal source outside the core (an allocator offering ready work) asks `Readiness(state.forest.nodes).ready(node)`
for a node it already knows is ready and grounded; it needs nothing else from the governor.

`TaskForest` is the forest F_t as the State keeps it: every node by id and the roots in insertion order. A fold
writes its nodes as a `Nodes` dict, a plain dict (it encodes, compares and decodes as one) that may carry `succ`,
the successor index of exactly its nodes' precedence edges (pred -> the nodes naming it, never written in place:
a draft that adds an edge copies the index and the list it extends), so the next fold starts from it instead of
scanning every node (governor.fold.forest_delta)."""

from __future__ import annotations

from typing import Protocol

import msgspec

from governor.model import Node, NodeState

HALTED = frozenset({NodeState.BLOCKED, NodeState.FROZEN, NodeState.ABANDONED})
_NONE: frozenset[str] = frozenset()


Succ = dict[str, list[str]]


class Nodes(dict[str, Node]):
    """The nodes of a folded forest with the successor index of their precedence edges, when known."""

    __slots__ = ("succ",)

    succ: Succ | None

    @classmethod
    def written_from(cls, src: dict[str, Node], succ: Succ | None) -> Nodes:
        """A copy of `src` to write; `succ` is its successor index (or None)."""
        out = cls(src)
        out.succ = succ
        return out


class TaskForest(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """F_t: the nodes by id and the roots in insertion order (written only through a fold draft)."""

    nodes: dict[str, Node] = {}
    roots: tuple[str, ...] = ()


class ForestView(Protocol):
    """Node states, predecessors and parents, possibly under an overlay (None: the node is unknown)."""

    def state_of(self, nid: str) -> NodeState | None: ...

    def preds_of(self, nid: str) -> tuple[str, ...]: ...

    def parent_of(self, nid: str) -> str | None: ...


def preds_done(nodes: dict[str, Node], node: Node) -> bool:
    """Pred(v, t) alone: every precedence predecessor of `node` and of its ancestors is completed (halted ancestors
    not considered)."""
    completed = NodeState.COMPLETED
    cur: Node | None = node
    while cur is not None:
        for p in cur.preds:
            if nodes[p].state is not completed:
                return False
        cur = nodes[cur.parent] if cur.parent is not None else None
    return True


class Readiness:
    """Pred(v, t) and "held by an ancestor" over one forest dict, ancestors memoised for this object's life."""

    __slots__ = ("nodes", "held", "_clear")

    def __init__(self, nodes: dict[str, Node], held: frozenset[str] = _NONE) -> None:
        self.nodes = nodes
        self.held = held
        self._clear: dict[str, bool] = {}

    def ancestry_clear(self, pid: str | None) -> bool:
        """Every ancestor from `pid` up is not halted, not held and has its predecessors completed."""
        clear, nodes, held = self._clear, self.nodes, self.held
        chain: list[str] = []
        ok = True
        completed = NodeState.COMPLETED
        blocked, frozen, abandoned = NodeState.BLOCKED, NodeState.FROZEN, NodeState.ABANDONED
        while pid is not None:
            known = clear.get(pid)
            if known is not None:
                ok = known
                break
            p = nodes[pid]
            chain.append(pid)
            st = p.state
            if st is blocked or st is frozen or st is abandoned or pid in held or any(
                nodes[q].state is not completed for q in p.preds
            ):
                ok = False
                break
            pid = p.parent
        for c in chain:
            clear[c] = ok
        return ok

    def ready(self, node: Node) -> bool:
        """Pred(v, t) holds for `node` and no ancestor holds it."""
        nodes, completed = self.nodes, NodeState.COMPLETED
        for q in node.preds:
            if nodes[q].state is not completed:
                return False
        parent = node.parent
        if parent is None:
            return True
        known = self._clear.get(parent)
        return self.ancestry_clear(parent) if known is None else known


def blocker(nid: str, view: ForestView, limit: int) -> tuple[str, str, NodeState | None] | None:
    """Why `nid` fails Pred or is held, walking at most `limit` + 1 levels: ("pred", p, state of p) for a predecessor
    of it or of an ancestor that is not completed, ("held", a, state of a) for a halted ancestor; None if neither."""
    cur: str | None = nid
    guard = 0
    completed = NodeState.COMPLETED
    while cur is not None and guard <= limit:
        guard += 1
        for pr in view.preds_of(cur):
            st = view.state_of(pr)
            if st is not completed:
                return ("pred", pr, st)
        if cur != nid:
            st = view.state_of(cur)
            if st is NodeState.BLOCKED or st is NodeState.FROZEN or st is NodeState.ABANDONED:
                return ("held", cur, st)
        cur = view.parent_of(cur)
    return None
