"""The shared coarse baseline gate (paper §4.1, "Experimental Setup"): non-governed methods "submit allocator
outputs to a shared baseline loop with coarse dependency, capability, energy, passability, duplicate, and lock
checks". This is that loop's gate, and nothing more.

Why a separate module, written apart from `governor.verify`. The comparison in Tables 3–5 is only meaningful if
the baselines get the checks a careful conventional dispatcher would run, and *not* the full verifier Ω; sharing
predicate code with Ω would blur exactly the line being measured. So this gate reads the blackboard directly and
judges only what the protocol table lists. The gate is the baselines' only protection: they compute their own
candidates and never read the governed frontier, locks or ECT (docs/design.md rule 14), so whatever reaches the ledger
got past these checks alone.

- coarse dependency (`dep`, DAG methods only — `coarse_gate`, used by dart-dag and lip-lp): every committed node
  exists, is READY with all its own predecessors completed, and the proposal's node triggers are legal moves of the
  transition table. Greedy and Random ("Dep: N" in the protocol table) use `coarse_gate_no_dep`, which skips
  readiness, predecessors and transition legality; a commit the forest cannot apply is then dropped by the cycle;
- duplicate (`dep`, every baseline): an already committed proposal id fails; a node already committed or running
  (to anyone) is not committed again; a node committed twice in one proposal, or given to other owners, fails;
- capability (`cap`): the owners are known, not lost or broken robots whose capabilities cover the node's;
- energy (`eng`): for each member, its CLAIMED travel energy + claimed execution energy + reserve ≤ its last
  reported energy. The claim is taken at face value: no belief recomputation, no other pending work;
- passability (`res`): no claimed or traced cell lies off the map, in the known-blocked set `state.belief.blocked`, or
  in a window of the declared site schedule (`governor.model.site_notice`) that is open at any tick of the
  proposal's interval (from the current tick to the latest predicted end). The declared schedule is mission
  specification every method receives ("same information"); what the baselines lack is the temporary-constraint
  ledger built from it and from the robots' reports (sensed hazards, protective holds, admission);
- lock (`res`): no lock on one of the node's required (non-shareable) resources is held by another node over an
  interval overlapping the proposal's predicted interval.

How coarse: the gate has a span setting (`SPANS`). `interval` (the default, every baseline's registered gate) judges
the time-dependent checks — declared windows and locks — over the proposal's whole predicted interval, as above.
`instant` judges them against the state at the proposal's tick only: a declared window counts when it is open at the
current tick, a lock when it is held at the current tick; what opens or is reserved later in the interval goes
unseen (one reading of the paper's "coarse"). The dependency, duplicate, capability and energy checks are checks of
the current state either way. The third setting of the baselines, `none` (their allocator's output committed
unchecked), is `accept_all` (forestboard.app.methods builds the variants).

Not checked (each reported ok with reason "not checked by the coarse gate"): temporal anchors and trace overlaps
(`temp`), the repair boundary, protective holds and admitted scene-temporary keepouts (sensed hazards) (`bd`),
and whether a claim is honest
with respect to the beliefs. Like Ω, the gate is total: any input gives one Check per predicate in PREDICATES
order, and an exception inside a check becomes that check's failure."""

from __future__ import annotations

import math
from collections.abc import Callable

from governor.derive.cache import Derived
from governor.model import ACTIVE, TRANSITIONS, UNAVAILABLE, NodeState, Trigger, site_notice, window_open
from governor.proposals import PREDICATES, Check, Proposal, Verdict
from governor.state.state import State

NOT_CHECKED = "not checked by the coarse gate"


def _overlap(a0: int, a1: int, b0: int, b1: int) -> bool:
    return a0 < b1 and b0 < a1


def _commits(p: Proposal) -> list[str]:
    return [ch.node for ch in p.delta_f.changes if ch.trigger is Trigger.COMMIT]


def _dep(p: Proposal, s: State, dependency: bool = True) -> str | None:
    """Coarse dependency (when `dependency`) and duplicate checks."""
    if p.id in s.books.committed:
        return f"duplicate: proposal {p.id} is already committed"
    inserted = {sp.id for sp in p.delta_f.insert}
    for sp in p.delta_f.insert:
        if sp.id in s.forest.nodes:
            return f"dependency: inserted node {sp.id} already exists"
        if sp.parent is not None and sp.parent not in s.forest.nodes:
            return f"dependency: inserted node {sp.id} has unknown parent {sp.parent}"
    seen: dict[str, NodeState] = {}
    for ch in p.delta_f.changes:
        if ch.node in inserted:
            return f"dependency: {ch.node} is inserted by this proposal; commit it in a later one"
        node = s.forest.nodes.get(ch.node)
        if node is None:
            return f"dependency: unknown node {ch.node}"
        cur = seen.get(ch.node, node.state)
        if ch.trigger is Trigger.COMMIT and cur in ACTIVE:
            return f"duplicate: {ch.node} is already {cur.value}"
        if not dependency:
            continue
        if ch.trigger is Trigger.COMMIT:
            if cur is not NodeState.READY:
                return f"dependency: {ch.node} is {cur.value}, not ready"
            waiting = [pr for pr in node.preds if s.forest.nodes[pr].state is not NodeState.COMPLETED]
            if waiting:
                return f"dependency: {ch.node} waits on predecessor {waiting[0]}"
        nxt = TRANSITIONS.get((cur, ch.trigger))
        if nxt is None:
            return f"dependency: {ch.trigger.value} is illegal for {ch.node} in state {cur.value}"
        seen[ch.node] = nxt
    committed = _commits(p)
    if len(committed) != len(set(committed)):
        return "duplicate: a node is committed twice in one proposal"
    for u in p.delta_b.tasks:
        if u.owner and u.node not in committed:
            task = s.board.tasks.get(u.node)
            if task is not None and task.owner and set(task.owner) != set(u.owner):
                return f"duplicate: {u.node} already has owners {list(task.owner)}"
    return None


def _cap(p: Proposal, s: State) -> str | None:
    """Coalition capabilities cover the node's required capabilities."""
    for u in p.delta_b.tasks:
        if not u.owner:
            continue
        node = s.forest.nodes.get(u.node)
        if node is None or node.attrs is None:
            return f"capability: {u.node} is unknown or not grounded"
        caps: set[str] = set()
        for rid in u.owner:
            robot = s.board.robots.get(rid)
            if robot is None:
                return f"capability: unknown robot {rid}"
            if robot.status in UNAVAILABLE:
                return f"capability: robot {rid} is {robot.status}"
            caps.update(robot.caps)
        missing = sorted(set(node.attrs.caps) - caps)
        if missing:
            return f"capability: coalition for {u.node} lacks {', '.join(missing)}"
    return None


def _eng(p: Proposal, s: State) -> str | None:
    """Claimed travel + execution energy + reserve within each member's reported energy."""
    claims = {c.robot: c for c in p.claims}
    members = set(p.coalition) | {t.robot for t in p.delta_b.trace_add}
    for rid in sorted(members):
        robot = s.board.robots.get(rid)
        if robot is None:
            return f"energy: unknown robot {rid}"
        claim = claims.get(rid)
        if claim is None:
            return f"energy: no energy claim from {rid}"
        need = claim.energy + claim.exec_energy + robot.reserve
        if not (math.isfinite(need) and claim.energy >= 0 and claim.exec_energy >= 0):
            return f"energy: {rid}'s claim is not a finite non-negative number"
        if need > robot.energy + 1e-9:
            return f"energy: {rid} claims {need:.6g} incl. reserve {robot.reserve:g}, reports {robot.energy:.6g}"
    return None


INTERVAL, INSTANT = "interval", "instant"
SPANS: tuple[str, ...] = (INTERVAL, INSTANT)


def _windows(p: Proposal, s: State, span: str = INTERVAL) -> dict[int, str]:
    """Cell -> id of a declared site window open at some tick from now to the proposal's latest predicted end
    (`instant`: open now)."""
    ends = [u.end for u in p.delta_b.tasks if u.end is not None] + [t.entry.end for t in p.delta_b.trace_add]
    last = max([s.clock.tick, *ends]) if span == INTERVAL else s.clock.tick
    out: dict[int, str] = {}
    for cid in sorted(s.board.constraints):
        c = s.board.constraints[cid]
        if site_notice(c) and window_open(c, s.clock.tick, last):
            for cell in c.scope.cells:
                out.setdefault(cell, cid)
    return out


def _res(p: Proposal, s: State, span: str = INTERVAL) -> str | None:
    """Passability against known-blocked cells and declared windows, and lock overlap on the node's required
    resources (over the proposal's interval, or at the current tick with `instant`)."""
    world = s.belief.world
    size = world.mu_e.width * world.mu_e.height if world is not None else None
    paths = [(c.robot, c.path) for c in p.claims] + [(t.robot, t.entry.path) for t in p.delta_b.trace_add]
    windows = _windows(p, s, span) if paths else {}
    for rid, path in paths:
        for cell in path:
            if size is not None and not 0 <= cell < size:
                return f"passability: {rid}'s path leaves the map at cell {cell}"
            if cell in s.belief.blocked:
                return f"passability: {rid}'s path crosses known-blocked cell {cell}"
            if cell in windows:
                return f"passability: {rid}'s path crosses cell {cell} of declared window {windows[cell]}"
    for u in p.delta_b.tasks:
        node = s.forest.nodes.get(u.node)
        if not u.owner or node is None:
            continue
        if span == INTERVAL and (u.start is None or u.end is None):
            return f"lock: {u.node} has no predicted interval to reserve its resources over"
        lo, hi = (u.start or 0, u.end or 0) if span == INTERVAL else (s.clock.tick, s.clock.tick + 1)
        required = set(node.attrs.resources if node.attrs is not None else ()) | set(u.reservation)
        required |= {g.resource for g in p.delta_b.locks_add if g.node == u.node}
        for r in sorted(required):
            spec = s.board.resources.get(r)
            if spec is not None and spec.shareable:
                continue
            for lk in s.board.locks.get(r, ()):
                if lk.node != u.node and _overlap(lo, hi, lk.start, lk.end):
                    return f"lock: {r} is held by {lk.node} over [{lk.start}, {lk.end})"
    return None


_CHECKS: dict[str, Callable[[Proposal, State], str | None]] = {"dep": _dep, "cap": _cap, "eng": _eng, "res": _res}


def coarse_gate(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """The shared baseline gate of the DAG methods: one Check per predicate in PREDICATES order; never raises."""
    return _gate(proposal, state, dependency=True)


def coarse_gate_no_dep(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """The shared baseline gate without its coarse dependency check (Greedy, Random: "Dep: N"); duplicates,
    capability, energy, passability and locks are checked as in `coarse_gate`."""
    return _gate(proposal, state, dependency=False)


def coarse_gate_instant(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """`coarse_gate` with windows and locks judged at the proposal's tick only (span `instant`)."""
    return _gate(proposal, state, dependency=True, span=INSTANT)


def coarse_gate_no_dep_instant(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """`coarse_gate_no_dep` with windows and locks judged at the proposal's tick only (span `instant`)."""
    return _gate(proposal, state, dependency=False, span=INSTANT)


def _gate(proposal: Proposal, state: State, *, dependency: bool, span: str = INTERVAL) -> Verdict:
    checks: list[Check] = []
    for name in PREDICATES:
        fn = _CHECKS.get(name)
        if fn is None:
            checks.append(Check(predicate=name, ok=True, reason=NOT_CHECKED))
            continue
        try:
            reason = (_dep(proposal, state, dependency) if name == "dep" else _res(proposal, state, span)
                      if name == "res" else fn(proposal, state))
        except Exception as exc:  # noqa: BLE001 - the gate is total
            reason = f"malformed proposal: {type(exc).__name__}: {exc}"[:200]
        checks.append(Check(predicate=name, ok=reason is None, reason=reason or ""))
    try:
        pid = proposal.id if isinstance(proposal.id, str) else repr(proposal.id)
    except Exception:  # noqa: BLE001
        pid = "?"
    return Verdict(proposal=pid, ok=all(c.ok for c in checks), checks=tuple(checks))


def accept_all(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """The no-verifier ablation's gate: every proposal passes (each predicate reported as not checked)."""
    checks = tuple(Check(predicate=name, ok=True, reason="no verifier") for name in PREDICATES)
    return Verdict(proposal=str(proposal.id), ok=True, checks=checks)
