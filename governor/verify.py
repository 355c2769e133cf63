"""The verifier Ω of §3.4 (the conjunction labelled eq:proposal_verification in the paper, and the appendix table of
verification predicates): Ω = Ω_dep ∧ Ω_cap ∧ Ω_eng ∧ Ω_temp ∧ Ω_res ∧ Ω_bd.

Why it is shaped like this. A proposal spells out exactly what a commit would write (ΔF, ΔB) and what its
proposer claims about travel (path, energy, ticks). Ω judges that claim against the blackboard's *beliefs*
(Assumption 1: completed/running states current, energies lower bounds, locks complete, beliefs not optimistic),
so Proposition 1 follows: if every predicate holds on (F_t, B_t), the atomic commit leaves the invariant I intact.
Ω never searches (DESIGN rule 11): an assignment costs O(|proposal| + path length + depth of its node) — the items
it names, their ancestors, the members' traces and the locks of the named resources; only structural edits (new
precedence edges, inserted nodes) walk the ancestors or subtree they touch. The ECT is not consulted: its hard
edges come from the same sources Ω reads directly (forest precedence and flow preconditions, verified-hard
order/sync/mutex/keepout constraints), and a repair's hard closure is already its `scope`. Anything per-state (produced outputs, the constraint index, belief cost fields) is
shared through the caller's `governor.cache.Derived`, keyed by the identity of the dict it is derived from, which
copy-on-write `evolve` replaces on every write.

Ω is total: `verify` returns a Verdict with one Check per predicate in PREDICATES order for any input, and a
malformed proposal (unknown names, NaN, cycles, duplicates, wrong kinds) fails the predicate it offends with a
reason. An exception inside one predicate is caught and becomes that predicate's failure, never an escape.

Conventions (see also governor.beliefs):
- Stale fence: a proposal made against version < state.epoch_version (before the open epoch began) or > state.version
  (a future it cannot have seen) fails Ω_dep; a proposal id already in state.committed fails Ω_dep (idempotency).
- Claims: the verifier recomputes E_trav and Δt_trav on beliefs; a claim below the estimate by more than
  REL_TOL (relative, plus ABS_TOL) is optimistic and fails Ω_eng; the larger of claim and estimate is then used.
- e_v^(r) = max(claimed exec energy, θ_v.e): every member is charged the node's full execution energy
  (conservative); the member's new trace entry must record at least E_trav + e_v^(r) as its pending energy.
- Traces are append-only: a member's new action starts at or after the end of its last committed entry, and its
  path starts at that entry's site (or at the robot's believed cell if its trace is empty).
- Proposal triggers are COMMIT, RELEASE, RETRY, BLOCK, UNBLOCK, FREEZE, THAW, ABANDON; READY/UNREADY/CLOSE are
  derived and START/COMPLETE/FAIL are owner reports, never proposals. A node inserted by a proposal is committed
  by a later one.
- A lock or trace change is also a touch of its node for Ω_bd."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from governor.beliefs import cell_of, to_ticks, travel
from governor.cache import Derived, constraint_index
from governor.cost import exec_ticks
from governor.forest import blocker
from governor.model import (
    ACTIVE,
    TRANSITIONS,
    Constraint,
    ConstraintStatus,
    Node,
    NodeSpec,
    NodeState,
    Trigger,
)
from governor.proposals import (
    PREDICATES,
    Check,
    LockGrant,
    Proposal,
    ProposalKind,
    Verdict,
)
from governor.state import State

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
_DEAD_DEP = frozenset({NodeState.FROZEN, NodeState.ABANDONED})
_UNAVAILABLE = frozenset({"lost", "broken"})
_STRICT = frozenset({ConstraintStatus.VERIFIED_HARD, ConstraintStatus.PROTECTIVE})

# -- per-state values, shared through the caller's Derived cache ---------------------------------------------


def _produced(state: State, cache: Derived | None) -> frozenset[str]:
    """Outputs O_v of every completed node (the flow preconditions they satisfy)."""
    known = cache.outputs if cache is not None else None
    if known is not None:
        for nodes, out in known:
            if nodes is state.nodes:
                return out
    result = frozenset(o for n in state.nodes.values() if n.state is NodeState.COMPLETED for o in n.contract.outputs)
    if known is not None:
        known.insert(0, (state.nodes, result))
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


class _Ctx:
    """The proposal's items indexed for the predicates, plus a simulation of ΔF's node states."""

    __slots__ = (
        "p", "s", "beta", "tick_s", "inserted", "dup_insert", "new_preds", "sim", "commits", "released",
        "dep_reason", "tasks", "dup_tasks", "trace_adds", "dup_traces", "claims", "dup_claims", "trace_removed",
        "locks_released", "lock_nodes_released", "_travel", "_est", "_rest", "cache", "idx",
    )

    def __init__(self, p: Proposal, s: State, beta: float, cache: Derived | None) -> None:
        self.p, self.s, self.beta, self.cache = p, s, beta, cache
        self.idx = constraint_index(s.constraints, s.tick, cache)
        self.tick_s = s.mission.params.tick_s if s.mission is not None else 1.0
        df, db = p.delta_f, p.delta_b
        self.inserted: dict[str, NodeSpec] = {}
        self.dup_insert: list[str] = []
        for sp in df.insert:
            if sp.id in self.inserted:
                self.dup_insert.append(sp.id)
            self.inserted[sp.id] = sp
        self.new_preds: dict[str, list[str]] = {}
        for e in df.add_preds:
            self.new_preds.setdefault(e.node, []).append(e.pred)
        self.sim: dict[str, NodeState] = {}
        self.commits: list[str] = []
        self.released: set[str] = set()
        self.dep_reason = self._simulate()
        self.tasks, self.dup_tasks = _index(db.tasks, _task_key)
        self.trace_adds, self.dup_traces = _index(db.trace_add, _robot_key)
        self.claims, self.dup_claims = _index(p.claims, _robot_key)
        self.trace_removed = {(t.robot, t.node) for t in db.trace_remove} if db.trace_remove else _NONE
        if db.locks_release:
            self.locks_released = {(r.resource, r.node) for r in db.locks_release}
            self.lock_nodes_released = {r.node for r in db.locks_release if r.resource == "*"} | self.released
        else:
            self.locks_released, self.lock_nodes_released = _NONE, self.released
        self._travel: dict[tuple[int, ...], tuple[str | None, float, float]] = {}
        self._est: dict[str, tuple[float, int, float, int]] = {}
        self._rest: dict[tuple[str, str], list[Any]] = {}

    # node views under the simulated ΔF

    def state_of(self, nid: str) -> NodeState | None:
        st = self.sim.get(nid)
        if st is not None:
            return st
        node = self.s.nodes.get(nid)
        if node is not None:
            return node.state
        return NodeState.OPEN if nid in self.inserted else None

    def preds_of(self, nid: str) -> tuple[str, ...]:
        node = self.s.nodes.get(nid)
        if node is not None:
            base: tuple[str, ...] = node.preds
        else:
            sp = self.inserted.get(nid)
            base = sp.preds if sp is not None else ()
        extra = self.new_preds.get(nid)
        return base + tuple(extra) if extra else base

    def parent_of(self, nid: str) -> str | None:
        node = self.s.nodes.get(nid)
        if node is not None:
            return node.parent
        sp = self.inserted.get(nid)
        return sp.parent if sp is not None else None

    def exists(self, nid: str) -> bool:
        return nid in self.s.nodes or nid in self.inserted

    def _simulate(self) -> str | None:
        """Apply ΔF's triggers to a node-state overlay in order; the first reason it cannot, or None."""
        nodes = self.s.nodes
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
        """Why `node` is not in the executable frontier (eq:executable_frontier) under the simulated ΔF, or None."""
        if not node.executable:
            return f"{node.id} is a composite; only executable nodes are committed"
        if node.attrs is None:
            return f"{node.id} is not grounded"
        why = blocker(node.id, self, len(self.s.nodes) + len(self.inserted))
        if why is not None:
            kind, who, st = why
            if kind == "pred":
                return f"{node.id} waits on predecessor {who} ({'unknown' if st is None else st.value})"
            return f"{node.id} is held by ancestor {who} ({st.value})"  # type: ignore[union-attr]
        missing = [c for c in node.contract.preconditions if c not in _produced(self.s, self.cache)]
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
                for e in self.s.robots[rid].trace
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
        robot = self.s.robots[rid]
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


def _bad_number(x: Any) -> bool:
    """True unless x is a finite non-negative int or float."""
    t = type(x)
    if t is float:
        return not (0.0 <= x < math.inf)
    if t is int:
        return x < 0
    return True


def _overlaps(a0: int, a1: int, b0: int, b1: int) -> bool:
    """max(starts) < min(ends): the appendix's resource-overlap test, spelled as four comparisons."""
    return a0 < b1 and b0 < a1 and a0 < a1 and b0 < b1


# -- the six predicates --------------------------------------------------------------------------------------


def _dep(c: _Ctx) -> str | None:
    """Ω_dep: idempotency, version fence, frontier, legal triggers, acyclic references to live nodes."""
    p, s = c.p, c.s
    if p.id in s.committed:
        return f"proposal {p.id} is already committed (v{s.committed[p.id]})"
    if not isinstance(p.version, int) or isinstance(p.version, bool):
        return "version is not an integer"
    if p.version < s.epoch_version:
        return f"stale: made at v{p.version}, the open epoch began at v{s.epoch_version}"
    if p.version > s.version:
        return f"made at future version v{p.version} (state is v{s.version})"
    if c.dup_insert:
        return f"inserted node {c.dup_insert[0]} repeats"
    for sp in p.delta_f.insert:
        if sp.id in s.nodes:
            return f"inserted node {sp.id} already exists"
    seen: set[str] = set()
    for sp in p.delta_f.insert:
        if sp.parent is not None:
            parent = s.nodes.get(sp.parent)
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


def _dead_pred(c: _Ctx, nid: str, pred: str) -> str | None:
    st = c.state_of(pred)
    if st is None:
        return f"{nid}: unknown predecessor {pred}"
    if st in _DEAD_DEP:
        return f"{nid} would depend on {st.value} node {pred}"
    return None


def _has_started_work(c: _Ctx, nid: str) -> bool:
    """True if `nid` or a descendant is committed, running or completed (bounded by the subtree)."""
    stack, seen = [nid], 0
    while stack and seen <= len(c.s.nodes):
        cur = stack.pop()
        seen += 1
        st = c.state_of(cur)
        if st in ACTIVE or st is NodeState.COMPLETED:
            return True
        node = c.s.nodes.get(cur)
        if node is not None:
            stack.extend(node.children)
    return False


def _cycle(c: _Ctx) -> str | None:
    """A new edge a → b closes a cycle iff b already reaches a: walk backwards (preds, parent) from a."""
    edges: list[tuple[str, str]] = [(e.pred, e.node) for e in c.p.delta_f.add_preds]
    for sp in c.p.delta_f.insert:
        edges.extend((pr, sp.id) for pr in sp.preds)
        if sp.parent is not None:
            edges.append((sp.parent, sp.id))
    limit = len(c.s.nodes) + len(c.inserted) + 1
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


def _cap(c: _Ctx) -> str | None:
    """Ω_cap: each assigned coalition exists, is available, covers κ_v, is large enough and allowed by ζ(v)."""
    p, s = c.p, c.s
    coalition = tuple(p.coalition)
    if len(set(coalition)) != len(coalition):
        return "coalition lists a robot twice"
    if c.dup_tasks:
        return f"task update for {c.dup_tasks[0]} repeats"
    for nid in c.commits:
        u = c.tasks.get(nid)
        if not coalition:
            return f"empty coalition for {nid}"
        if u is None or not u.owner:
            return f"no owners recorded for committed node {nid}"
        if set(u.owner) != set(coalition) or len(u.owner) != len(coalition):
            return f"owners of {nid} {list(u.owner)} differ from the coalition {list(coalition)}"
    members = set(coalition)
    for u in p.delta_b.tasks:
        node = s.nodes.get(u.node)
        if node is None or not node.executable:
            return f"task update for {'unknown' if node is None else 'composite'} node {u.node}"
        if not u.owner:
            if c.active_after(u.node):
                return f"task update strips the owners of active node {u.node}"
            continue
        if not c.active_after(u.node):
            return f"owners set on {u.node}, which is not committed"
        if node.attrs is None:
            return f"{u.node} is not grounded"
        if len(set(u.owner)) != len(u.owner):
            return f"owners of {u.node} repeat a robot"
        caps: set[str] = set()
        for rid in u.owner:
            robot = s.robots.get(rid)
            if robot is None:
                return f"unknown robot {rid}"
            if robot.status in _UNAVAILABLE:
                return f"robot {rid} is {robot.status}"
            if rid not in members:
                return f"owner {rid} of {u.node} is not in the coalition"
            cand = node.contract.candidates
            if cand and rid not in cand:
                return f"robot {rid} is not a candidate for {u.node}"
            caps.update(robot.caps)
        if len(u.owner) < node.attrs.team:
            return f"{u.node} needs a team of {node.attrs.team}, coalition has {len(u.owner)}"
        missing = sorted(set(node.attrs.caps) - caps)
        if missing:
            return f"coalition for {u.node} lacks {', '.join(missing)}"
    return None


def _eng(c: _Ctx) -> str | None:
    """Ω_eng: per member, a non-optimistic travel claim and E_trav + e_v + pending + reserve ≤ E_r(t)."""
    p, s = c.p, c.s
    if c.dup_traces:
        return f"robot {c.dup_traces[0]} gets two trace entries"
    if c.dup_claims:
        return f"robot {c.dup_claims[0]} has two travel claims"
    for u in p.delta_b.tasks:
        if not u.owner:
            continue
        for rid in u.owner:
            if rid in c.trace_adds:
                continue
            robot = s.robots.get(rid)
            kept = robot is not None and any(
                e.node == u.node and e.start == u.start and e.end == u.end and (rid, u.node) not in c.trace_removed
                for e in robot.trace
            )
            if not kept:
                return f"no trace entry for {rid} on {u.node}"
    for t in p.delta_b.trace_remove:
        if t.robot in c.trace_adds or not c.active_after(t.node) or t.node in c.released:
            continue
        u = c.tasks.get(t.node)
        task = s.tasks.get(t.node)
        owners = u.owner if u is not None else (task.owner if task is not None else ())
        if t.robot in owners:
            return f"{t.robot} would own active {t.node} without a trace entry"
    for rid, add in c.trace_adds.items():
        robot = s.robots.get(rid)
        if robot is None:
            return f"trace entry for unknown robot {rid}"
        entry = add.entry
        u = c.tasks.get(entry.node)
        if u is None or rid not in u.owner:
            return f"trace entry of {rid} on {entry.node} has no task update naming it"
        node = s.nodes.get(entry.node)
        if node is None or node.attrs is None:
            return f"{entry.node} is not grounded"
        if any(e.node == entry.node for e in robot.trace) and (rid, entry.node) not in c.trace_removed:
            return f"{rid} already has a trace entry for {entry.node}"
        claim = c.claims.get(rid)
        if claim is None:
            return f"no travel claim from {rid}"
        if claim.path != entry.path and tuple(claim.path) != tuple(entry.path):
            return f"{rid}'s trace path differs from its claim"
        if _bad_number(claim.energy) or _bad_number(claim.exec_energy) or _bad_number(entry.energy):
            for label, x in (
                ("claimed energy", claim.energy),
                ("claimed exec energy", claim.exec_energy),
                ("trace energy", entry.energy),
            ):
                if _bad_number(x):
                    return f"{rid}: {label} {x!r} is not a finite non-negative number"
        if type(claim.ticks) is not int or claim.ticks < 0:
            return f"{rid}: claimed ticks {claim.ticks!r} is not a non-negative integer"
        if _bad_number(robot.energy) or _bad_number(robot.reserve):
            return f"{rid}: reported energy {robot.energy!r} / reserve {robot.reserve!r} is not usable"
        if s.world is not None:
            why = _endpoints(c, rid, entry.node, claim.path)
            if why:
                return why
        try:
            est_e, est_t, used_e, _ = c.estimate(rid)
        except ValueError as exc:
            return str(exc)
        if claim.energy < est_e * (1 - REL_TOL) - ABS_TOL:
            return f"{rid} claims E_trav {claim.energy:.6g}, beliefs give {est_e:.6g}"
        if claim.ticks < est_t:
            return f"{rid} claims {claim.ticks} travel ticks, beliefs give {est_t}"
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


def _endpoints(c: _Ctx, rid: str, nid: str, path: Sequence[int]) -> str | None:
    """The claimed path starts where the member will be and ends at the node's site cell."""
    s = c.s
    world = s.world
    assert world is not None
    if not path:
        return f"{rid} claims an empty path"
    robot = s.robots[rid]
    rest = c.remaining_trace(rid, nid)
    last = max(rest, key=_entry_order) if rest else None
    try:
        if last is not None:
            prev = s.nodes.get(last.node)
            if prev is None or prev.attrs is None:
                return f"{rid}'s last trace entry {last.node} has no site"
            start = cell_of(world, prev.attrs.x, prev.attrs.y, c.cache)
        else:
            start = cell_of(world, robot.x, robot.y, c.cache)
        attrs = s.nodes[nid].attrs
        assert attrs is not None
        goal = cell_of(world, attrs.x, attrs.y, c.cache)
    except ValueError as exc:
        return f"{rid} to {nid}: {exc}"
    if path[0] != start:
        where = "its believed cell" if last is None else f"the site of {last.node}"
        return f"{rid}'s path starts at cell {path[0]}, not at {where} (cell {start})"
    if path[-1] != goal:
        return f"{rid}'s path ends at cell {path[-1]}, not at the site of {nid} (cell {goal})"
    return None


def _temp(c: _Ctx) -> str | None:
    """Ω_temp: anchors, now, travel + execution fit the interval, traces stay ordered, hard order/sync hold."""
    p, s = c.p, c.s
    idx = c.idx
    for u in p.delta_b.tasks:
        if not u.owner:
            continue
        node = s.nodes.get(u.node)
        attrs = node.attrs if node is not None else None
        if node is None or attrs is None:
            continue  # Ω_cap names it
        a, b = u.start, u.end
        if not isinstance(a, int) or not isinstance(b, int) or isinstance(a, bool) or isinstance(b, bool):
            return f"{u.node} has no predicted interval"
        if a < s.tick:
            return f"{u.node} starts at {a}, before now ({s.tick})"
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
            robot = s.robots[rid]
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
                if _overlaps(a, b, e.start, e.end):
                    return f"{u.node} [{a}, {b}) overlaps {rid}'s entry {e.node} [{e.start}, {e.end})"
                if e.end > a:
                    return f"{u.node} starts before the end of {rid}'s last entry {e.node} ({e.end})"
        try:
            tau = exec_ticks(attrs.work, powers, c.tick_s)
        except ValueError as exc:
            return f"{u.node}: {exc}"
        if b - a < travel_ticks + tau:
            return f"{u.node} needs {travel_ticks} travel + {tau} work ticks, interval gives {b - a}"
        task = s.tasks.get(u.node)
        if task is not None and u.node not in c.commits and u.node not in c.released:
            for rid in task.owner:
                if rid not in u.owner and (rid, u.node) not in c.trace_removed:
                    return f"{rid} leaves {u.node} but keeps its trace entry"
        for con in idx.hard_by_node.get(u.node, ()):
            why = _hard_temporal(c, con, u.node, a, b)
            if why:
                return why
    return None


def _interval_of(c: _Ctx, nid: str) -> tuple[int, int] | None:
    """The committed interval of another node, if it is (still) active or completed."""
    st = c.state_of(nid)
    if id(st) not in _ACTIVE_IDS:
        return None
    u = c.tasks.get(nid)
    if u is not None and u.owner and u.start is not None and u.end is not None:
        return (u.start, u.end)
    task = c.s.tasks.get(nid)
    if task is None or task.start is None or task.end is None:
        return None
    return (task.start, task.end)


def _hard_temporal(c: _Ctx, con: Constraint, nid: str, a: int, b: int) -> str | None:
    nodes = con.scope.nodes
    if con.type == "order" and len(nodes) >= 2:
        first, second = nodes[0], nodes[1]
        if nid == second and c.state_of(first) is not NodeState.COMPLETED:
            iv = _interval_of(c, first)
            if iv is None or iv[1] > a:
                return f"order {con.id}: {nid} must start after {first} ends"
        if nid == first:
            iv = _interval_of(c, second)
            if c.state_of(second) is NodeState.COMPLETED or (iv is not None and b > iv[0]):
                return f"order {con.id}: {nid} must end before {second} starts"
    elif con.type == "sync":
        for other in nodes:
            if other == nid:
                continue
            iv = _interval_of(c, other)
            if iv is not None and iv[0] != a:
                return f"sync {con.id}: {nid} must start with {other} at {iv[0]}"
    return None


def _res(c: _Ctx) -> str | None:
    """Ω_res: required resources reserved and locked over the interval, no overlap on a non-shareable resource,
    verified-hard mutexes respected, every claimed path passable (spatial access)."""
    p, s = c.p, c.s
    grants: dict[tuple[str, str], LockGrant] = {}
    coalition = set(p.coalition)
    for g in p.delta_b.locks_add:
        key = (g.resource, g.node)
        if key in grants:
            return f"lock on {g.resource} for {g.node} is granted twice"
        grants[key] = g
        spec = s.resources.get(g.resource)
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
            continue
        for lk in s.locks.get(g.resource, ()):
            if (g.resource, lk.node) in c.locks_released or lk.node in c.lock_nodes_released:
                continue
            holder = s.nodes.get(lk.node)
            if holder is not None and holder.state in ACTIVE:
                # Assumption 1: a lock holds until its holder is done — an overrunning holder keeps it
                return f"{g.resource} is locked by {lk.node} (predicted [{lk.start}, {lk.end}), held until done)"
            if _overlaps(g.start, g.end, lk.start, lk.end):
                return f"{g.resource} is locked by {lk.node} over [{lk.start}, {lk.end})"
        for (r2, n2), g2 in grants.items():
            if r2 == g.resource and n2 != g.node and _overlaps(g.start, g.end, g2.start, g2.end):
                return f"{g.resource} is granted to both {n2} and {g.node}"
    for rel in p.delta_b.locks_release:
        if rel.node in c.tasks or not c.active_after(rel.node):
            continue
        node = s.nodes.get(rel.node)
        needs = node.attrs.resources if node is not None and node.attrs is not None else ()
        for r in needs:
            if (rel.resource == "*" or rel.resource == r) and (r, rel.node) not in grants:
                return f"releases {r} from active {rel.node}, which still needs it"
    idx = c.idx
    for u in p.delta_b.tasks:
        if not u.owner:
            continue
        node = s.nodes.get(u.node)
        attrs = node.attrs if node is not None else None
        if attrs is None:
            continue  # Ω_cap names it
        for r in attrs.resources:
            if r not in s.resources:
                return f"{u.node} needs unknown resource {r}"
            if r not in u.reservation:
                return f"{u.node} does not reserve {r}"
            g = grants.get((r, u.node))
            if g is None:
                held = [
                    lk
                    for lk in s.locks.get(r, ())
                    if lk.node == u.node and lk.start <= (u.start or 0) and lk.end >= (u.end or 0)
                ]
                if not held or u.node in c.lock_nodes_released or (r, u.node) in c.locks_released:
                    return f"{u.node} has no lock on {r}"
            elif not (g.start <= (u.start or 0) and g.end >= (u.end or 0)):
                return f"lock on {r} [{g.start}, {g.end}) does not cover {u.node}'s interval"
        for con in idx.hard_by_node.get(u.node, ()):
            if con.type != "mutex" or u.start is None or u.end is None:
                continue
            for other in con.scope.nodes:
                iv = _interval_of(c, other) if other != u.node else None
                if iv is not None and _overlaps(u.start, u.end, iv[0], iv[1]):
                    return f"mutex {con.id}: {u.node} overlaps {other} [{iv[0]}, {iv[1]})"
    for rid, add in c.trace_adds.items():
        if s.world is None:
            continue
        reason, _, _ = c.travel(add.entry.path)
        if reason is not None:
            return f"{rid}'s path to {add.entry.node}: {reason}"
    return None


def _bd(c: _Ctx) -> str | None:
    """Ω_bd: completed work untouched, repairs stay in their scope, protected commitments and safety holds kept."""
    p, s = c.p, c.s
    df, db = p.delta_f, p.delta_b
    touched: set[str] = {ch.node for ch in df.changes}
    touched.update([u.node for u in db.tasks])
    touched.update([g.node for g in db.locks_add])
    touched.update([a.entry.node for a in db.trace_add])
    if df.insert or df.add_preds or db.locks_release or db.trace_remove:
        touched.update(sp.parent for sp in df.insert if sp.parent is not None)
        touched.update(e.node for e in df.add_preds)
        touched.update(r.node for r in db.locks_release)
        touched.update(t.node for t in db.trace_remove)
        touched -= set(c.inserted)
    nodes = s.nodes
    done = [n for n in touched if n in nodes and nodes[n].state is NodeState.COMPLETED]
    if done:
        return f"touches completed node {min(done)}"
    for t in db.trace_remove:
        if t.robot not in s.robots:
            return f"trace removal for unknown robot {t.robot}"
    if p.repair is not None:
        rep = s.repairs.get(p.repair)
        if rep is None:
            return f"unknown repair {p.repair}"
        if rep.status == "blocked" or (rep.status == "repaired" and rep.epoch != s.epoch):
            return f"repair {p.repair} is {rep.status}"
        outside = sorted(touched - set(rep.scope))
        if outside:
            return f"touches {outside[0]} outside repair {p.repair}'s scope"
    else:
        outside = touched.difference(p.scope)
        if outside:
            return f"touches {min(outside)} outside its scope"
        if c.released or db.locks_release or db.trace_remove:
            for nid in sorted(c.released | {r.node for r in db.locks_release} | {t.node for t in db.trace_remove}):
                node = s.nodes.get(nid)
                if node is not None and node.state in ACTIVE:
                    return f"releases active commitment {nid} outside a repair"
    seen: set[str] = set()
    for con in db.constraints_add:
        if con.id in s.constraints or con.id in seen:
            return f"constraint {con.id} already exists"
        seen.add(con.id)
    for ch in db.constraints_change:
        old = s.constraints.get(ch.id)
        if old is None:
            return f"unknown constraint {ch.id}"
        protected = old.status is ConstraintStatus.PROTECTIVE or old.safety_critical
        if protected and ch.status not in _STRICT:
            what = "safety-critical" if old.safety_critical else "protective"
            return f"may not weaken {what} constraint {ch.id} to {getattr(ch.status, 'value', ch.status)}"
    idx = c.idx
    if idx.hold_nodes:
        for nid in sorted(touched | set(p.scope)):
            cid = idx.hold_nodes.get(nid)
            if cid:
                return f"{nid} is under protective hold {cid}"
    if idx.hold_robots:
        robots = set(p.coalition) | set(c.trace_adds) | {r for u in db.tasks for r in u.owner}
        for rid in sorted(robots):
            cid = idx.hold_robots.get(rid)
            if cid:
                return f"robot {rid} is under protective hold {cid}"
    if idx.hold_resources or idx.hold_zones:
        for g in db.locks_add:
            cid = idx.hold_resources.get(g.resource)
            spec = s.resources.get(g.resource)
            zone = spec.zone if spec is not None else None
            cid = cid or (idx.hold_zones.get(zone) if zone is not None else None)
            if cid:
                return f"resource {g.resource} is under protective hold {cid}"
    if idx.hold_zones:
        for nid in sorted(touched | set(p.scope)):
            node = s.nodes.get(nid)
            for z in node.contract.zones if node is not None else ():
                if z in idx.hold_zones:
                    return f"{nid}'s zone {z} is under protective hold {idx.hold_zones[z]}"
    if idx.hold_cells:
        for rid in sorted(c.trace_adds):
            for cell in c.trace_adds[rid].entry.path:
                cid = idx.hold_cells.get(cell)
                if cid:
                    return f"{rid}'s path enters cell {cell} of protective hold {cid}"
        for cl in p.claims:
            for cell in cl.path:
                cid = idx.hold_cells.get(cell)
                if cid:
                    return f"{cl.robot}'s path enters cell {cell} of protective hold {cid}"
    return None


_PREDICATE_FNS: tuple[tuple[str, Callable[[_Ctx], str | None]], ...] = (
    ("dep", _dep),
    ("cap", _cap),
    ("eng", _eng),
    ("temp", _temp),
    ("res", _res),
    ("bd", _bd),
)
assert tuple(name for name, _ in _PREDICATE_FNS) == PREDICATES
_OK = {name: Check(predicate=name, ok=True) for name in PREDICATES}


def _malformed(exc: BaseException) -> str:
    text = f"malformed proposal: {type(exc).__name__}: {exc}"
    return text if len(text) <= 200 else text[:197] + "..."


def verify(
    proposal: Proposal, state: State, *, beta: float | None = None, cache: Derived | None = None
) -> Verdict:
    """Ω(p, F_t, B_t): one Check per predicate in PREDICATES order; never raises. `cache` shares per-state values
    (beliefs, constraint index, produced outputs) between calls; None computes them afresh."""
    try:
        pid = proposal.id if isinstance(proposal.id, str) else repr(proposal.id)
    except Exception:  # noqa: BLE001 - Ω is total
        pid = "?"
    checks: list[Check] = []
    try:
        if beta is None:
            beta = state.mission.params.beta if state.mission is not None else 1.0
        ctx: _Ctx | None = _Ctx(proposal, state, float(beta), cache)
        setup = ""
    except Exception as exc:  # noqa: BLE001 - Ω is total
        ctx, setup = None, _malformed(exc)
    ok_all = True
    for name, fn in _PREDICATE_FNS:
        if ctx is None:
            reason: str | None = setup
        else:
            try:
                reason = fn(ctx)
            except Exception as exc:  # noqa: BLE001 - a malformed proposal fails the predicate it broke
                reason = _malformed(exc)
        if reason is None:
            checks.append(_OK[name])
        else:
            ok_all = False
            checks.append(Check(predicate=name, ok=False, reason=reason or "failed"))
    return Verdict(proposal=pid, ok=ok_all, checks=tuple(checks))


def verify_all(
    proposals: Iterable[Proposal], state: State, *, beta: float | None = None, cache: Derived | None = None
) -> list[Verdict]:
    """Ω for each proposal against the same state, in order, sharing one cache (a fresh one when None)."""
    shared = Derived() if cache is None else cache
    return [verify(p, state, beta=beta, cache=shared) for p in proposals]
