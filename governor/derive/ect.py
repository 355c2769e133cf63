"""The execution coupling topology G^ECT_t = (U_t, R_t) = Π_ECT(F_t, B_t), Eqs. (6)-(8) of the paper
(eq:ect_projection, eq:ect_graph, eq:ect_edges): derived, never stored.

The ECT is recomputed from a state at a version (docs/design.md rule 4); nothing in it is canonical, so two replicas that
agree on the state digest agree on the ECT byte for byte (every tuple below is sorted).

Units (the appendix's antichain cut C^cut_t). A node is *exposed* when it is executable and its state is ready,
committed, running, failed or blocked: work that the decision cycle is currently reasoning about. A composite whose
subtree holds exposed work is opened: it is not a unit itself and each child is cut in turn; a composite whose
subtree holds no exposed work (all open, frozen, completed or abandoned) stays closed and its whole subtree is one
unit anchored at it; an executable node is always a leaf unit. Descending from every root this way yields anchors of
which none is a descendant of another, and whose subtrees are disjoint and cover every node except the opened
composites above the cut (the *spine*). A spine composite belongs to no unit; `ECT.cover(v)` maps it to the units
below it, so a disturbance or a precedence edge on a branch reaches the whole branch.

Edges R_t between distinct units (couplings inside one unit vanish: the unit is the level of reasoning):
- pre: a precedence edge p -> v of the forest, lifted to cover(p) -> cover(v); an `order` constraint that is
  verified-hard adds pre edges along scope.nodes.
- flow: a token in O_p (outputs) and in P_c (preconditions) of another node, lifted producer -> consumer.
- mutex: two non-terminal grounded nodes in different units that require the same non-shareable resource of θ_v.ρ
  (undeclared resources count as non-shareable), and verified-hard `mutex` constraints.
- spatial: two non-terminal nodes that share a contract zone Z_v, and verified-hard `spatial`/`keepout`
  constraints.
- sync: verified-hard `sync` constraints.
- soft: verified-soft constraints of any type, and `preference` constraints.
A constraint couples the units covering its scope: named nodes, plus non-terminal nodes in its zones or requiring its
resources. Only live constraints count (`until` is None or later than `state.clock.tick`). Candidate, rejected and expired
constraints are hypotheses or history and give no edge; protective constraints are verifier guards (frontier,
Ω_bd), not topology, and give no edge either. pre and flow edges are directed (a -> b); the others are stored once
per unordered pair with a < b.

`hard_closure` is cl_{R^hard} of Eq. (12) (eq:affected_subforest): it follows pre and flow edges downstream only
(a disturbed producer disturbs its consumers; a consumer's trouble does not reach back into finished or upstream
work, which becomes boundary context instead) and mutex, sync and spatial edges both ways (either side of a shared
resource, a rendezvous or a shared space can invalidate the other). Soft edges never enter it."""

from __future__ import annotations

import itertools
from collections.abc import Iterable

import msgspec

from governor.model import ConstraintStatus, NodeState
from governor.state.state import State

EDGE_TYPES: tuple[str, ...] = ("pre", "flow", "mutex", "sync", "spatial", "soft")
HARD_TYPES = frozenset({"pre", "flow", "mutex", "sync", "spatial"})
DIRECTED = frozenset({"pre", "flow"})
EXPOSED = frozenset(
    {NodeState.READY, NodeState.COMMITTED, NodeState.RUNNING, NodeState.FAILED, NodeState.BLOCKED}
)
_EXPOSED_IDS = frozenset(map(id, EXPOSED))  # membership by identity: hashing an Enum member runs Python code
_COMPLETED, _ABANDONED = NodeState.COMPLETED, NodeState.ABANDONED
_HARD_CONSTRAINT_EDGE = {"sync": "sync", "mutex": "mutex", "spatial": "spatial", "keepout": "spatial"}


class Unit(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """An execution unit u_i = Subtree(α(u_i)): its anchor and its sorted member nodes."""

    anchor: str
    nodes: tuple[str, ...]


class Edge(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """A typed coupling between unit anchors `a` and `b`, and the fact that induced it."""

    type: str
    a: str
    b: str
    source: str


class ECT(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """G^ECT at `version`: units sorted by anchor, edges sorted, node -> anchor index, spine -> anchors below."""

    version: int
    units: tuple[Unit, ...]
    edges: tuple[Edge, ...]
    index: dict[str, str]
    spine: dict[str, tuple[str, ...]]

    def unit_of(self, node: str) -> str | None:
        """The anchor of the unit holding `node` (None for a spine composite or an unknown node)."""
        return self.index.get(node)

    def cover(self, node: str) -> tuple[str, ...]:
        """Anchors of the units that meet Subtree(node): its own unit, or every unit below a spine composite."""
        anchor = self.index.get(node)
        return (anchor,) if anchor is not None else self.spine.get(node, ())


def derive_ect(state: State) -> ECT:
    """Π_ECT(F_t, B_t): the exposed unit cut and its typed coupling edges at `state.version`."""
    index, units, spine = _cut(state)
    cover: dict[str, tuple[str, ...]] = {n: (a,) for n, a in index.items()}
    cover.update(spine)
    edges = _edges(state, cover)
    return ECT(
        version=state.version,
        units=units,
        edges=tuple(Edge(type=t, a=a, b=b, source=s) for t, a, b, s in sorted(edges)),
        index=index,
        spine=spine,
    )


def _cut(state: State) -> tuple[dict[str, str], tuple[Unit, ...], dict[str, tuple[str, ...]]]:
    """The antichain cut by the exposure rule: node -> anchor, the units, and spine composite -> anchors below."""
    nodes = state.forest.nodes
    opened: set[str] = set()
    for node in nodes.values():
        if node.executable and id(node.state) in _EXPOSED_IDS:
            p = node.parent
            while p is not None and p not in opened:
                opened.add(p)
                p = nodes[p].parent
    index: dict[str, str] = {}
    units: list[Unit] = []
    below: dict[str, list[str]] = {c: [] for c in opened}
    stack = [n.id for n in nodes.values() if n.parent is None]
    while stack:
        nid = stack.pop()
        node = nodes[nid]
        if nid in opened:
            stack.extend(node.children)
            continue
        if node.children:
            members = [nid]
            sub = list(node.children)
            while sub:
                m = sub.pop()
                members.append(m)
                sub.extend(nodes[m].children)
            members.sort()
            for m in members:
                index[m] = nid
            units.append(Unit(anchor=nid, nodes=tuple(members)))
        else:
            index[nid] = nid
            units.append(Unit(anchor=nid, nodes=(nid,)))
        p = node.parent
        while p is not None:
            below[p].append(nid)
            p = nodes[p].parent
    units.sort(key=lambda u: u.anchor)
    spine = {c: tuple(sorted(below[c])) for c in sorted(opened)}
    return index, tuple(units), spine


def _edges(state: State, cover: dict[str, tuple[str, ...]]) -> set[tuple[str, str, str, str]]:
    """Every (type, a, b, source) coupling between distinct units."""
    declared = state.board.resources
    out: set[tuple[str, str, str, str]] = set()
    users, zoned = _node_edges(state, cover, out)
    for r, us in users.items():
        spec = declared.get(r)
        if spec is None or not spec.shareable:
            _pairs(out, "mutex", us, f"resource:{r}")
    for z, us in zoned.items():
        _pairs(out, "spatial", us, f"zone:{z}")
    _constraint_edges(state, cover, users, zoned, out)
    return out


def _node_edges(state: State, cover: dict[str, tuple[str, ...]], out: set[tuple[str, str, str, str]]
                ) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """Add the precedence and token-flow edges of the nodes to `out`; the units of the non-terminal nodes requiring
    each resource and lying in each zone."""
    nodes = state.forest.nodes
    producers: dict[str, list[str]] = {}
    consumers: dict[str, list[str]] = {}
    users: dict[str, set[str]] = {}  # resource -> units of non-terminal nodes requiring it
    zoned: dict[str, set[str]] = {}  # zone -> units of non-terminal nodes in it
    for node in nodes.values():
        v = node.id
        cv = cover[v]
        for p in node.preds:
            src = f"pred:{p}->{v}"
            for a in cover[p]:
                for b in cv:
                    if a != b:
                        out.add(("pre", a, b, src))
        contract = node.contract
        for tok in contract.outputs:
            producers.setdefault(tok, []).append(v)
        for tok in contract.preconditions:
            consumers.setdefault(tok, []).append(v)
        st = node.state
        if st is _COMPLETED or st is _ABANDONED:
            continue
        if node.attrs is not None:
            for r in node.attrs.resources:
                users.setdefault(r, set()).update(cv)
        for z in contract.zones:
            zoned.setdefault(z, set()).update(cv)
    for tok, cons in consumers.items():
        for p in producers.get(tok, ()):
            for q in cons:
                if p == q:
                    continue
                src = f"token:{tok}:{p}->{q}"
                for a in cover[p]:
                    for b in cover[q]:
                        if a != b:
                            out.add(("flow", a, b, src))
    return users, zoned


def _constraint_edges(state: State, cover: dict[str, tuple[str, ...]], users: dict[str, set[str]],
                      zoned: dict[str, set[str]], out: set[tuple[str, str, str, str]]) -> None:
    """Add the edges of the verified constraints in force to `out`: a hard order chains its nodes' units, any
    other couples every pair of the units its scope (nodes, zones, resources) covers."""
    tick = state.clock.tick
    for c in state.board.constraints.values():
        if c.status not in (ConstraintStatus.VERIFIED_HARD, ConstraintStatus.VERIFIED_SOFT):
            continue
        if c.until is not None and c.until <= tick:
            continue
        src = f"constraint:{c.id}"
        soft = c.status is ConstraintStatus.VERIFIED_SOFT or c.type == "preference"
        if not soft and c.type == "order":
            named = [n for n in c.scope.nodes if n in cover]
            for x, y in itertools.pairwise(named):
                for a in cover[x]:
                    for b in cover[y]:
                        if a != b:
                            out.add(("pre", a, b, src))
            continue
        kind = "soft" if soft else _HARD_CONSTRAINT_EDGE.get(c.type)
        if kind is None:
            continue
        members: set[str] = set()
        for n in c.scope.nodes:
            members.update(cover.get(n, ()))
        for z in c.scope.zones:
            members.update(zoned.get(z, ()))
        for r in c.scope.resources:
            members.update(users.get(r, ()))
        _pairs(out, kind, members, src)


def _pairs(out: set[tuple[str, str, str, str]], kind: str, units: Iterable[str], source: str) -> None:
    """One undirected edge (a < b) for every pair of the given units."""
    us = sorted(set(units))
    for i, a in enumerate(us):
        for b in us[i + 1 :]:
            out.add((kind, a, b, source))


def hard_adjacency(ect: ECT) -> dict[str, set[str]]:
    """Anchor -> anchors one hard edge away in the closure's direction (pre/flow downstream, others both ways)."""
    adj: dict[str, set[str]] = {}
    for e in ect.edges:
        if e.type not in HARD_TYPES:
            continue
        adj.setdefault(e.a, set()).add(e.b)
        if e.type not in DIRECTED:
            adj.setdefault(e.b, set()).add(e.a)
    return adj


def hard_closure(ect: ECT, anchors: Iterable[str]) -> frozenset[str]:
    """cl_{R^hard}(anchors): the anchors and every unit reachable from them over hard edges (Eq. 12)."""
    adj = hard_adjacency(ect)
    seen = set(anchors)
    stack = list(seen)
    while stack:
        for b in adj.get(stack.pop(), ()):
            if b not in seen:
                seen.add(b)
                stack.append(b)
    return frozenset(seen)


def ect_summary(ect: ECT) -> dict[str, int | dict[str, int]]:
    """{"units": N, "edges": {type: count}} with all six edge types present."""
    counts = dict.fromkeys(EDGE_TYPES, 0)
    for e in ect.edges:
        counts[e.type] += 1
    return {"units": len(ect.units), "edges": counts}
