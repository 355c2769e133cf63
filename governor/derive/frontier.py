"""The executable frontier V^front_t, Eq. (4) of the paper (eq:executable_frontier): the executable nodes a
proposal may commit right now.

A node v is on the frontier when all of these hold at `state.clock.tick`:

- g_v(t) = grounded: θ_v is known (`attrs` is set);
- Pred(v, t): every precedence predecessor of v *and of every ancestor of v* is completed (a composite's
  predecessors gate its whole subtree, as in `evolve`);
- Res(v, t): no resource in θ_v.ρ that is non-shareable is locked by another node over an interval that has not
  ended, i.e. a lock [start, end) held by a node other than v with `end > state.clock.tick` (a future reservation counts:
  the frontier offers only work that can claim its resources now and keep them). A resource the blackboard does
  not declare is treated as non-shareable. Locks whose interval is over (`end <= tick`) do not block; an overrunning
  holder is the verifier's Ω_res business, not the frontier's;
- χ_v(t) = ready;
- no live protective hold covers v: a PROTECTIVE constraint that has not expired (`until` is None or
  `until > tick`) whose scope names v, one of v's ancestors, one of v's contract zones or one of v's resources
  (protective holds are verifier guards, never ECT edges, but they keep risky work off the frontier);
- no ancestor of v is blocked, frozen or abandoned (Pred and the ancestor hold are `governor.state.forest.Readiness`).

`evolve` keeps χ_v = ready consistent with grounding and Pred, so most of the conditions are re-checked here to make
the frontier safe against any state, not to second-guess the fold. Ancestor results are memoised per call, so the
cost is linear in the forest (well under a millisecond for an XL mission).

Each epoch asks twice (at open, and at assignment after the reports are recorded). A `Derived` cache remembers
the last answer with what it was computed from: the forest, the locks, the constraints and the declared resources
by identity (copy-on-write `evolve` replaces a dict when it writes to it) and the tick. The frontier depends on the
tick only through `lock end > tick` and `protective until > tick`, so it also holds at another tick when no lock
end and no protective expiry lies between the two; when the reports changed neither the forest nor the locks, the
second answer is the first."""

from __future__ import annotations


from governor.derive.cache import Derived, constraint_index
from governor.state.forest import Readiness
from governor.model import ACTIVE, ConstraintStatus, NodeState
from governor.state.state import State


def protective_holds(
    state: State, cache: Derived | None = None
) -> tuple[frozenset[str], frozenset[str], frozenset[str]]:
    """The (nodes, zones, resources) named by live protective constraints at `state.clock.tick` (governor.state.blackboard)."""
    return constraint_index(state.board.constraints, state.clock.tick, cache).holds()


def busy_resources(state: State) -> dict[str, frozenset[str]]:
    """Non-shareable resource -> nodes holding a lock on it that has not ended at `state.clock.tick`, or whose holder
    is still active (an overrunning holder keeps its lock until it is done, as the verifier's Ω_res holds)."""
    tick = state.clock.tick
    declared = state.board.resources
    nodes = state.forest.nodes
    out: dict[str, frozenset[str]] = {}
    for rid, held in state.board.locks.items():
        spec = declared.get(rid)
        if spec is not None and spec.shareable:
            continue
        holders = frozenset(lk.node for lk in held
                            if lk.end > tick or (lk.node in nodes and nodes[lk.node].state in ACTIVE))
        if holders:
            out[rid] = holders
    return out


def _same_at(state: State, tick: int) -> bool:
    """Every tick comparison the frontier makes comes out the same at `tick` as at `state.clock.tick`."""
    now = state.clock.tick
    if now == tick:
        return True
    lo, hi = (tick, now) if tick < now else (now, tick)
    for held in state.board.locks.values():
        for lk in held:
            if lo < lk.end <= hi:
                return False
    for c in state.board.constraints.values():
        if c.status is ConstraintStatus.PROTECTIVE and c.until is not None and lo < c.until <= hi:
            return False
    return True


def frontier(state: State, cache: Derived | None = None) -> tuple[str, ...]:
    """Sorted ids of the executable nodes on the frontier V^front_t (Eq. 4); `cache` remembers the last answer."""
    if cache is None:
        return _frontier(state, None)
    last = cache.frontier
    if (
        last is not None
        and last[0] is state.forest.nodes
        and last[1] is state.board.locks
        and last[2] is state.board.constraints
        and last[3] is state.board.resources
        and _same_at(state, last[4])
    ):
        return last[5]  # type: ignore[no-any-return]
    out = _frontier(state, cache)
    cache.frontier = (state.forest.nodes, state.board.locks, state.board.constraints, state.board.resources, state.clock.tick, out)
    return out


def _frontier(state: State, cache: Derived | None) -> tuple[str, ...]:
    nodes = state.forest.nodes
    hold_nodes, hold_zones, hold_res = protective_holds(state, cache)
    busy = busy_resources(state)
    query = Readiness(nodes, hold_nodes)
    out: list[str] = []
    ready = NodeState.READY
    for node in nodes.values():
        if node.state is not ready or not node.executable:
            continue
        attrs = node.attrs
        if attrs is None or node.id in hold_nodes:
            continue
        if hold_zones and not hold_zones.isdisjoint(node.contract.zones):
            continue
        if attrs.resources and (not hold_res.isdisjoint(attrs.resources) or _taken(busy, attrs.resources, node.id)):
            continue
        if query.ready(node):
            out.append(node.id)
    out.sort()
    return tuple(out)


def _taken(busy: dict[str, frozenset[str]], resources: tuple[str, ...], nid: str) -> bool:
    """Some resource of `nid` is busy with a holder other than `nid`."""
    for r in resources:
        holders = busy.get(r)
        if holders is not None and (len(holders) > 1 or nid not in holders):
            return True
    return False
