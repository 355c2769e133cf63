"""What every predicate of Ω reads: the proposal indexed once, a simulation of ΔF's node states, and the
per-state values shared through the caller's Derived cache.

`Ctx` is built once per verification. It indexes the proposal's task updates, trace entries and claims by node or
robot (remembering repeats, which the predicates reject), simulates ΔF's triggers over a node-state overlay in
order (so Ω_dep sees the first trigger that cannot fire, and every later predicate reads the states the commit
would leave), and remembers per-robot travel estimates and surviving trace entries for the predicates that share
them. It is a `governor.state.forest.ForestView`: the frontier test of a committed node walks the forest through it.

Conventions shared by the predicates:
- Claims: the verifier recomputes E_trav and Δt_trav on beliefs; a claim below the estimate by more than
  REL_TOL (relative, plus ABS_TOL) is optimistic and fails Ω_eng; the larger of claim and estimate is then used.
- Proposal triggers are PROPOSAL_TRIGGERS; READY/UNREADY/CLOSE are derived and START/COMPLETE/FAIL are owner
  reports, never proposals. A node inserted by a proposal is committed by a later one.
- Intervals are [start, end) ticks; two overlap when max(starts) < min(ends) (`overlaps`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from governor.derive.beliefs import travel
from governor.derive.cost import to_ticks
from governor.state.blackboard import ConstraintIndex
from governor.derive.cache import READ_SIZE, Derived, constraint_index
from governor.state.forest import blocker
from governor.model import ACTIVE, TRANSITIONS, Node, NodeSpec, NodeState, Trigger
from governor.proposals import Proposal
from governor.state.state import State

REL_TOL = 1e-6
ABS_TOL = 1e-9

PROPOSAL_TRIGGERS = frozenset(
    {
        Trigger.COMMIT,
        Trigger.RELEASE,
        Trigger.RETRY,
        Trigger.BLOCK,
        Trigger.UNBLOCK,
        Trigger.FREEZE,
        Trigger.THAW,
        Trigger.ABANDON,
    }
)
# Enum members hash through a Python-level __hash__; the hot checks key on member identity instead.
_TRANSITION_IDS = {(id(a), id(t)): b for (a, t), b in TRANSITIONS.items()}
_TRIGGER_IDS = frozenset(id(t) for t in PROPOSAL_TRIGGERS)
_ACTIVE_IDS = frozenset(id(x) for x in ACTIVE)

# -- per-state values, shared through the caller's Derived cache ---------------------------------------------


def produced(state: State, cache: Derived | None) -> frozenset[str]:
    """Outputs O_v of every completed node (the flow preconditions they satisfy)."""
    known = cache.outputs if cache is not None else None
    if known is not None:
        for nodes, out in known:
            if nodes is state.forest.nodes:
                return out
    result = frozenset(o for n in state.forest.nodes.values() if n.state is NodeState.COMPLETED for o in n.contract.outputs)
    if known is not None:
        known.insert(0, (state.forest.nodes, result))
        del known[4:]
    return result


# -- the proposal, read once -----------------------------------------------------------------------------------


_NONE: frozenset[Any] = frozenset()


def _task_key(u: Any) -> str:
    return u.node  # type: ignore[no-any-return]


def _robot_key(x: Any) -> str:
    return x.robot  # type: ignore[no-any-return]


def _index(items: Sequence[Any], key: Callable[[Any], str]) -> tuple[dict[str, Any], list[str]]:
    """Items by key, and the keys that repeat."""
    if len(items) == 1:
        one = items[0]
        return {key(one): one}, []
    out: dict[str, Any] = {}
    dups: list[str] = []
    for it in items:
        k = key(it)
        if k in out:
            dups.append(k)
        out[k] = it
    return out, dups


def _read(p: Proposal, cache: Derived | None) -> tuple[Any, ...]:
    """The proposal's items indexed by node or robot, with the keys that repeat (remembered per proposal object in
    `cache`: a candidate re-verified after another commit is not read again)."""
    known = cache.read if cache is not None else None
    if known is not None:
        hit = known.get(id(p))
        if hit is not None and hit[0] is p:
            return hit[1]  # type: ignore[no-any-return]
    df, db = p.delta_f, p.delta_b
    inserted: dict[str, NodeSpec] = {}
    dup_insert: list[str] = []
    for sp in df.insert:
        if sp.id in inserted:
            dup_insert.append(sp.id)
        inserted[sp.id] = sp
    new_preds: dict[str, list[str]] = {}
    for e in df.add_preds:
        new_preds.setdefault(e.node, []).append(e.pred)
    tasks, dup_tasks = _index(db.tasks, _task_key)
    trace_adds, dup_traces = _index(db.trace_add, _robot_key)
    claims, dup_claims = _index(p.claims, _robot_key)
    trace_removed = {(t.robot, t.node) for t in db.trace_remove} if db.trace_remove else _NONE
    if db.locks_release:
        locks_released: frozenset[Any] | set[Any] = {(r.resource, r.node) for r in db.locks_release}
        star: set[str] | None = {r.node for r in db.locks_release if r.resource == "*"}
    else:
        locks_released, star = _NONE, None
    out = (inserted, dup_insert, new_preds, tasks, dup_tasks, trace_adds, dup_traces, claims, dup_claims,
           trace_removed, locks_released, star)
    if known is not None:
        if len(known) >= READ_SIZE:
            known.clear()
        known[id(p)] = (p, out)
    return out


class Ctx:
    """The proposal's items indexed for the predicates, plus a simulation of ΔF's node states."""

    __slots__ = (
        "p", "s", "beta", "tick_s", "inserted", "dup_insert", "new_preds", "sim", "commits", "released",
        "dep_reason", "tasks", "dup_tasks", "trace_adds", "dup_traces", "claims", "dup_claims", "trace_removed",
        "locks_released", "lock_nodes_released", "_travel", "_est", "_rest", "cache", "idx",
    )

    def __init__(self, p: Proposal, s: State, beta: float, cache: Derived | None) -> None:
        self.p, self.s, self.beta, self.cache = p, s, beta, cache
        self.idx: ConstraintIndex = constraint_index(s.board.constraints, s.clock.tick, cache)
        self.tick_s = s.mission.params.tick_s
        (
            self.inserted, self.dup_insert, self.new_preds, self.tasks, self.dup_tasks, self.trace_adds,
            self.dup_traces, self.claims, self.dup_claims, self.trace_removed, self.locks_released, star,
        ) = _read(p, cache)
        self.sim: dict[str, NodeState] = {}
        self.commits: list[str] = []
        self.released: set[str] = set()
        self.dep_reason = self._simulate()
        self.lock_nodes_released = star | self.released if star is not None else self.released
        self._travel: dict[tuple[int, ...], tuple[str | None, float, float]] = {}
        self._est: dict[str, tuple[float, int, float, int]] = {}
        self._rest: dict[tuple[str, str], list[Any]] = {}

    # node views under the simulated ΔF

    def state_of(self, nid: str) -> NodeState | None:
        st = self.sim.get(nid)
        if st is not None:
            return st
        node = self.s.forest.nodes.get(nid)
        if node is not None:
            return node.state
        return NodeState.OPEN if nid in self.inserted else None

    def preds_of(self, nid: str) -> tuple[str, ...]:
        node = self.s.forest.nodes.get(nid)
        if node is not None:
            base: tuple[str, ...] = node.preds
        else:
            sp = self.inserted.get(nid)
            base = sp.preds if sp is not None else ()
        extra = self.new_preds.get(nid)
        return base + tuple(extra) if extra else base

    def parent_of(self, nid: str) -> str | None:
        node = self.s.forest.nodes.get(nid)
        if node is not None:
            return node.parent
        sp = self.inserted.get(nid)
        return sp.parent if sp is not None else None

    def exists(self, nid: str) -> bool:
        return nid in self.s.forest.nodes or nid in self.inserted

    def _simulate(self) -> str | None:
        """Apply ΔF's triggers to a node-state overlay in order; the first reason it cannot, or None."""
        nodes = self.s.forest.nodes
        for ch in self.p.delta_f.changes:
            nid, trig = ch.node, ch.trigger
            if id(trig) not in _TRIGGER_IDS:
                return f"{getattr(trig, 'value', trig)!s} on {nid} is not a proposal trigger"
            cur = self.state_of(nid)
            if cur is None:
                return f"unknown node {nid}"
            if trig is Trigger.COMMIT:
                node = nodes.get(nid)
                if node is None:
                    return f"{nid} is inserted by this proposal; commit it in a later one"
                why = self._frontier(node) if cur in (NodeState.OPEN, NodeState.READY) else None
                if why is not None:
                    return why
            nxt = _TRANSITION_IDS.get((id(cur), id(trig)))
            if nxt is None:
                return f"{trig.value} is illegal for {nid} in state {cur.value}"
            if trig is Trigger.COMMIT:
                self.commits.append(nid)
            if id(cur) in _ACTIVE_IDS and id(nxt) not in _ACTIVE_IDS:
                self.released.add(nid)
            self.sim[nid] = nxt
        return None

    def _frontier(self, node: Node) -> str | None:
        """Why `node` is not in the executable frontier (eq:executable_frontier) under the simulated ΔF, or None.
        Before any overlay (no simulated change, insert or new edge yet) the answer is a function of the forest
        dict alone, so it is shared through the cache between every bid for the node against that dict."""
        cache = self.cache
        if cache is None or self.sim or self.inserted or self.new_preds:
            return self._frontier_walk(node)
        known = cache.ready
        nodes = self.s.forest.nodes
        if known is None or known[0] is not nodes:
            known = cache.ready = (nodes, {})
        memo = known[1]
        nid = node.id
        if nid in memo:
            return memo[nid]  # type: ignore[no-any-return]
        why = memo[nid] = self._frontier_walk(node)
        return why

    def _frontier_walk(self, node: Node) -> str | None:
        if not node.executable:
            return f"{node.id} is a composite; only executable nodes are committed"
        if node.attrs is None:
            return f"{node.id} is not grounded"
        why = blocker(node.id, self, len(self.s.forest.nodes) + len(self.inserted))
        if why is not None:
            kind, who, st = why
            if kind == "pred":
                return f"{node.id} waits on predecessor {who} ({'unknown' if st is None else st.value})"
            return f"{node.id} is held by ancestor {who} ({st.value})"  # type: ignore[union-attr]
        missing = [c for c in node.contract.preconditions if c not in produced(self.s, self.cache)]
        if missing:
            return f"{node.id} precondition {missing[0]!r} is not produced by a completed node"
        return None

    def active_after(self, nid: str) -> bool:
        return id(self.state_of(nid)) in _ACTIVE_IDS

    def remaining_trace(self, rid: str, node: str) -> list[Any]:
        """The member's committed trace entries that survive this proposal, excluding `node`'s own."""
        hit = self._rest.get((rid, node))
        if hit is None:
            removed, released = self.trace_removed, self.released
            hit = [
                e
                for e in self.s.board.robots[rid].trace
                if e.node != node and (rid, e.node) not in removed and e.node not in released
            ]
            self._rest[(rid, node)] = hit
        return hit

    def estimate(self, rid: str) -> tuple[float, int, float, int]:
        """(belief E_trav, belief ticks, energy used, ticks used) for the member's claim (ValueError if none)."""
        hit = self._est.get(rid)
        if hit is not None:
            return hit
        claim = self.claims[rid]
        robot = self.s.board.robots[rid]
        reason, e, t = self.travel(claim.path)
        if math.isnan(e) or math.isnan(t):
            raise ValueError(f"{rid}'s path cannot be priced: {reason or 'beliefs along it are not numbers'}")
        if not (math.isfinite(e) and math.isfinite(t)):
            raise ValueError(f"beliefs along {rid}'s path are not finite")
        energy = robot.eta_e * e
        ticks = to_ticks(robot.eta_t * t, self.tick_s)
        out = (energy, ticks, max(float(claim.energy), energy), max(int(claim.ticks), ticks))
        self._est[rid] = out
        return out

    def travel(self, path: tuple[int, ...]) -> tuple[str | None, float, float]:
        """beliefs.travel once per distinct path (a claim's path and its trace entry's: equal, rarely one object)."""
        hit = self._travel.get(path)
        if hit is None:
            hit = travel(self.s, path, self.beta, self.cache)
            self._travel[path] = hit
        return hit


def bad_number(x: Any) -> bool:
    """True unless x is a finite non-negative int or float."""
    t = type(x)
    if t is float:
        return not (0.0 <= x < math.inf)
    if t is int:
        return x < 0
    return True


def overlaps(a0: int, a1: int, b0: int, b1: int) -> bool:
    """max(starts) < min(ends): the appendix's resource-overlap test, spelled as four comparisons."""
    return a0 < b1 and b0 < a1 and a0 < a1 and b0 < b1


def interval_of(c: Ctx, nid: str) -> tuple[int, int] | None:
    """The committed interval of another node, if it is (still) active or completed."""
    st = c.state_of(nid)
    if id(st) not in _ACTIVE_IDS:
        return None
    u = c.tasks.get(nid)
    if u is not None and u.owner and u.start is not None and u.end is not None:
        return (u.start, u.end)
    task = c.s.board.tasks.get(nid)
    if task is None or task.start is None or task.end is None:
        return None
    return (task.start, task.end)
