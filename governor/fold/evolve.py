"""The one transition function. `evolve(state, event) -> state` is the only way mission state changes; replay is a
fold of it over the ledger, and the live governor uses the same function.

No I/O, no clock, no randomness, no dependence on dict order. A `Draft` makes folding cheap: it starts as a shallow
copy of a State and copies each dict (nodes, locks, ...) the first time it writes to it, so the input State is
never touched and a fold of many events copies each dict at most once. Records inside dicts are frozen and are
replaced, never edited. An event that does not apply (unknown node, illegal trigger, duplicate commit...) raises a
GovernorError and the Draft must be discarded; `evolve` and `fold` therefore never return a half-applied state.

Derived transitions happen inside the event that causes them, deterministically: an executable node becomes ready
when it is grounded and every predecessor (its own and its ancestors') is completed; a composite closes when all
its children are completed; a composite that is blocked, frozen or abandoned takes readiness from every node below
it (and gives it back when it resumes); a node leaving an active state releases its locks and its entries in robot
traces."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import msgspec

from governor.fold.board_delta import apply_blackboard_delta, change_constraint, rewritten
from governor.errors import NotApplicable, UndeclaredMission
from governor.events import (
    AgentAnswered,
    BranchBlocked,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    InputRejected,
    MissionDeclared,
    MissionEnded,
    NodeGrounded,
    NodeTransitioned,
    ProposalReceived,
    RepairScoped,
    RobotLost,
    VerificationRecorded,
    event_kind,
)
from governor.events import ClearSeen, ObstacleSeen, TerrainMeasured
from governor.state.forest import Readiness, preds_done
from governor.model import ACTIVE, Node, NodeSpec, NodeState, RepairStatus, RobotStatus, Trigger, next_state
from governor.proposals import BlackboardDelta, ForestDelta
from governor.state.belief import observe_terrain, terrain_problem
from governor.state.state import Lock, Mission, RepairRecord, RobotRecord, State, TaskRecord

replace = msgspec.structs.replace


class Draft:
    """A State under construction: reads see every change applied so far; the source State is never modified."""

    def __init__(self, state: State) -> None:
        self.state = replace(state)
        self._copied: dict[str, dict[Any, Any]] = {}
        self._succ: dict[str, list[str]] | None = None

    def w(self, name: str) -> dict[Any, Any]:
        """The named dict of the draft, copied on first write."""
        copied = self._copied.get(name)
        if copied is None:
            copied = self._copied[name] = dict(getattr(self.state, name))
            setattr(self.state, name, copied)
        return copied

    def apply(self, event: Event) -> None:
        """Apply one event in place (raises GovernorError if it does not apply)."""
        s = self.state
        handler = _HANDLERS.get(type(event))
        if handler is not None and s.mission is not None and not s.ended:
            handler(self, event)
        elif isinstance(event, MissionDeclared):
            if s.mission is not None:
                raise UndeclaredMission("mission-declared", "the mission is already declared")
            _declare(self, event)
        elif s.mission is None:
            raise UndeclaredMission(event_kind(event), "no mission declared yet")
        elif s.ended:
            raise NotApplicable(event_kind(event), "the mission has ended")
        else:
            raise NotApplicable(event_kind(event), "no transition for this event type")
        s.version += 1

    # -- forest helpers -------------------------------------------------------------------------------------

    def node(self, node_id: str, kind: str) -> Node:
        node = self.state.nodes.get(node_id)
        if node is None:
            raise NotApplicable(kind, f"unknown node {node_id!r}")
        return node

    def trigger(self, node_id: str, trigger: Trigger, kind: str, reason: str = "") -> None:
        """Apply a node trigger through the transition table, with its derived effects."""
        node = self.node(node_id, kind)
        if trigger is Trigger.CLOSE and node.executable:
            raise NotApplicable(kind, f"node {node_id!r} is executable; only composites close")
        if trigger is Trigger.COMMIT and not node.executable:
            raise NotApplicable(kind, f"node {node_id!r} is a composite; only executable nodes are committed")
        new = next_state(node_id, node.state, trigger)
        self.w("nodes")[node_id] = replace(node, state=new)
        if node.state in ACTIVE and new not in ACTIVE:
            self._release(node_id, clear_owner=new is not NodeState.COMPLETED, reason=reason,
                          failed=new is NodeState.FAILED)
        if new is NodeState.COMPLETED:
            self.state.progress_epoch = self.state.epoch
            self._after_completion(node)
        elif new in (NodeState.OPEN, NodeState.READY) or not node.executable:
            self.refresh_ready()  # a composite halting or resuming takes or gives readiness to its subtree

    def _release(self, node_id: str, clear_owner: bool, reason: str, failed: bool = False) -> None:
        task = self.state.tasks.get(node_id)
        owners = task.owner if task else ()
        self.release_locks(node_id)
        robots = self.w("robots")
        for rid in owners:
            robot = robots.get(rid)
            if robot is not None and any(e.node == node_id for e in robot.trace):
                robots[rid] = replace(robot, trace=tuple(e for e in robot.trace if e.node != node_id))
        if task is not None and clear_owner:
            diag = task.diagnostics + ((reason,) if reason else ())
            self.w("tasks")[node_id] = replace(
                task, owner=(), reservation=(), start=None, end=None, diagnostics=diag, proposal=None,
                failed_by=owners if failed else task.failed_by,
            )

    def release_locks(self, node_id: str) -> None:
        locks = self.state.locks
        touched = [r for r, held in locks.items() if any(lk.node == node_id for lk in held)]
        if touched:
            wl = self.w("locks")
            for r in touched:
                rest = tuple(lk for lk in wl[r] if lk.node != node_id)
                if rest:
                    wl[r] = rest
                else:
                    del wl[r]

    def _after_completion(self, node: Node) -> None:
        task = self.state.tasks.get(node.id)
        if task is not None:
            self.w("tasks")[node.id] = replace(task, progress=1.0)
        parent = node.parent
        nodes = self.state.nodes
        done = {node.id}
        while parent is not None:
            p = nodes[parent]
            if p.state is not NodeState.OPEN or not all(
                nodes[c].state is NodeState.COMPLETED for c in p.children
            ):
                break
            self.w("nodes")[parent] = replace(p, state=NodeState.COMPLETED)
            done.add(parent)
            parent = p.parent
        self.refresh_after(done)

    def refresh_after(self, done: set[str]) -> None:
        """refresh_ready after the nodes `done` completed: only their successors (and the subtrees of successor
        composites) can gain readiness, and nothing loses it, so only those are refreshed."""
        succ = self.successors(done)
        if not succ:
            return
        nodes = self.state.nodes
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
        self.refresh_ready([nodes[i] for i in dict.fromkeys(ids)])

    def successors(self, done: set[str]) -> list[Node]:
        """The nodes with a precedence predecessor in `done`, from an index built on first use and kept by insert
        and add_preds for the life of the Draft."""
        index = self._succ
        if index is None:
            index = self._succ = {}
            for n in self.state.nodes.values():
                for p in n.preds:
                    index.setdefault(p, []).append(n.id)
        nodes = self.state.nodes
        return [nodes[i] for i in dict.fromkeys(i for x in done for i in index.get(x, ()))]

    def add_successor(self, pred: str, node_id: str) -> None:
        """Record the precedence edge pred -> node in the successor index (if it is built)."""
        if self._succ is not None:
            self._succ.setdefault(pred, []).append(node_id)

    def preds_done(self, node: Node) -> bool:
        """Pred(v, t): every precedence predecessor of v and of its ancestors is completed."""
        return preds_done(self.state.nodes, node)

    def refresh_ready(self, only: Iterable[Node] | None = None) -> None:
        """Move open, grounded executable nodes whose predecessors are done to ready (and back, if not); `only`
        restricts the pass to the given nodes. One pass, linear in nodes + precedence edges (forest.Readiness)."""
        nodes = self.state.nodes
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
            wn = self.w("nodes")
            for n in changes:
                wn[n.id] = n

    def insert(self, specs: Iterable[NodeSpec], kind: str, under: str | None = None) -> None:
        """Insert new nodes (an expansion, a diagnostic branch, rework) below existing or new parents."""
        wn = self.w("nodes")
        specs = tuple(specs)
        new_ids = [sp.id for sp in specs]
        if len(set(new_ids)) != len(new_ids):
            raise NotApplicable(kind, "inserted node ids repeat")
        for sp in specs:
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
                self.state.roots = self.state.roots + (sp.id,)
            else:
                if parent not in wn:
                    raise NotApplicable(kind, f"node {sp.id!r}: unknown parent {parent!r}")
                p = wn[parent]
                if p.executable:
                    raise NotApplicable(kind, f"node {sp.id!r}: parent {parent!r} is executable")
                wn[parent] = replace(p, children=p.children + (sp.id,))
            if sp.executable:
                self.w("tasks")[sp.id] = TaskRecord(node=sp.id)
        for sp in specs:
            for pred in sp.preds:
                if pred not in wn:
                    raise NotApplicable(kind, f"node {sp.id!r}: unknown predecessor {pred!r}")
                self.add_successor(pred, sp.id)
        # No existing node can name a new one as predecessor or parent, so a new cycle lies among the new nodes.
        _check_acyclic({i: wn[i] for i in new_ids}, kind)
        self.refresh_ready([wn[i] for i in new_ids])  # inserting changes no existing node's readiness

    def freeze(self) -> State:
        """The finished State (the Draft must not be used afterwards)."""
        return self.state


def _check_acyclic(nodes: dict[str, Node], kind: str) -> None:
    """Precedence plus decomposition must stay a DAG (Kahn's algorithm over sorted ids; edges from nodes outside
    `nodes` are ignored, so a subgraph can be checked on its own)."""
    indeg: dict[str, int] = {n: 0 for n in nodes}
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
        n = stack.pop()
        seen += 1
        for m in out[n]:
            indeg[m] -= 1
            if indeg[m] == 0:
                stack.append(m)
    if seen != len(nodes):
        raise NotApplicable(kind, "precedence edges form a cycle")


# -- handlers -----------------------------------------------------------------------------------------------


def _declare(d: Draft, e: MissionDeclared) -> None:
    s = d.state
    s.mission = Mission(mission=e.mission, scenario=e.scenario, seed=e.seed, method=e.method, params=e.params,
                        blackboard=e.blackboard)
    s.world = e.world
    robots = d.w("robots")
    for r in e.robots:
        if r.id in robots:
            raise NotApplicable("mission-declared", f"robot {r.id!r} declared twice")
        robots[r.id] = RobotRecord(
            id=r.id,
            caps=r.caps,
            power=r.power,
            capacity=r.capacity,
            reserve=r.reserve,
            eta_e=r.eta_e,
            eta_t=r.eta_t,
            sensor_radius=r.sensor_radius,
            x=r.x,
            y=r.y,
            energy=r.capacity,
        )
    res = d.w("resources")
    for rs in e.resources:
        res[rs.id] = rs
    if e.world is not None:
        d.w("blocked").update({c: "declared" for c in e.world.blocked})
    # parents first, so that every child finds its parent
    by_id = {n.id: n for n in e.nodes}
    order = sorted(e.nodes, key=lambda sp: _depth(sp, by_id))
    d.insert(order, "mission-declared")
    cs = d.w("constraints")
    for c in e.constraints:
        cs[c.id] = c


def _depth(spec: NodeSpec, by_id: dict[str, NodeSpec]) -> int:
    depth, cur, guard = 0, spec, 0
    while cur.parent is not None and cur.parent in by_id and guard <= len(by_id):
        cur, depth, guard = by_id[cur.parent], depth + 1, guard + 1
    return depth


def _epoch_started(d: Draft, e: EpochStarted) -> None:
    s = d.state
    if e.epoch <= s.epoch and s.epochs:
        raise NotApplicable("epoch-started", f"epoch {e.epoch} does not follow {s.epoch}")
    s.epoch, s.tick = e.epoch, e.tick
    s.epoch_version = s.version + 1
    s.epochs += 1
    if s.proposals:
        d.w("proposals").clear()


def _epoch_ended(d: Draft, e: EpochEnded) -> None:
    if e.epoch != d.state.epoch:
        raise NotApplicable("epoch-ended", f"epoch {e.epoch} is not the open epoch {d.state.epoch}")
    d.state.tick = e.tick


def _feedback(d: Draft, e: FeedbackRecorded) -> None:
    robot = d.state.robots.get(e.robot)
    if robot is None:
        raise NotApplicable("feedback", f"unknown robot {e.robot!r}")
    status = RobotStatus.LOST if robot.status is RobotStatus.LOST else e.status
    d.w("robots")[e.robot] = replace(robot, x=e.x, y=e.y, energy=e.energy, status=status, tick=e.tick)
    if e.node is not None:
        task = d.state.tasks.get(e.node)
        if task is not None and e.robot in task.owner:
            d.w("tasks")[e.node] = replace(task, progress=e.progress)
    _observe(d, e)


def _observe(d: Draft, e: FeedbackRecorded) -> None:
    """The observations of one feedback into the world belief (blocked, sensed and terrain cells)."""
    seen = f"{e.robot}@{e.tick}"
    for ob in e.observations:
        if isinstance(ob, ObstacleSeen):
            d.w("blocked").update(dict.fromkeys(ob.cells, seen))
        elif isinstance(ob, ClearSeen):
            if not d.state.blocked.keys().isdisjoint(ob.cells):
                blocked = d.w("blocked")
                for c in ob.cells:
                    blocked.pop(c, None)
            d.w("sensed").update(dict.fromkeys(ob.cells, seen))
        elif isinstance(ob, TerrainMeasured):  # a measurement: the Kalman update of governor.state.belief, from the prior
            why = terrain_problem(d.state.world, ob)
            if why is not None:
                raise NotApplicable("feedback", why)
            observe_terrain(d.state.world, d.w("cells"), ob)  # type: ignore[arg-type]


def _node_transitioned(d: Draft, e: NodeTransitioned) -> None:
    d.trigger(e.node, e.trigger, "node-transitioned", e.reason)


def _node_grounded(d: Draft, e: NodeGrounded) -> None:
    if e.node not in d.state.nodes and e.attrs is None:
        # an outcome revealed new work that no placeholder stood for: `node` names the revelation
        if not e.expansion:
            raise NotApplicable("node-grounded", f"unknown node {e.node!r} and nothing revealed")
        d.insert(e.expansion, "node-grounded", under=e.node)
        if e.add_preds:
            apply_forest_delta(d, ForestDelta(add_preds=e.add_preds), "node-grounded")
        return
    node = d.node(e.node, "node-grounded")
    if node.attrs is not None or not node.executable:
        raise NotApplicable("node-grounded", f"node {e.node!r} is already grounded")
    if node.state is not NodeState.OPEN:
        raise NotApplicable("node-grounded", f"node {e.node!r} is {node.state.value}, not open")
    if e.attrs is None:
        if not e.expansion:
            raise NotApplicable("node-grounded", f"node {e.node!r}: a composite grounding needs its children")
        d.w("nodes")[e.node] = replace(node, executable=False, expandable=False)
        del d.w("tasks")[e.node]
    else:
        d.w("nodes")[e.node] = replace(node, attrs=e.attrs, expandable=False)
    if e.expansion:
        d.insert(e.expansion, "node-grounded", under=e.node)
    if e.add_preds:
        apply_forest_delta(d, ForestDelta(add_preds=e.add_preds), "node-grounded")  # refreshes every node
    else:
        d.refresh_ready([d.state.nodes[e.node]])  # grounding changes only the grounded node's own readiness


def _proposal_received(d: Draft, e: ProposalReceived) -> None:
    if e.proposal.id not in d.state.proposals:
        d.w("proposals")[e.proposal.id] = e.proposal


def _verification(d: Draft, e: VerificationRecorded) -> None:
    if e.nodes:
        ver = d.w("verifications")
        for n in e.nodes:
            ver[n] = e.verdict
    if not e.verdict.ok:
        rej = d.w("rejections")
        for pred in e.verdict.failed():
            rej[pred] = rej.get(pred, 0) + 1
        if e.verdict.proposal in d.state.proposals:
            del d.w("proposals")[e.verdict.proposal]


def _committed(d: Draft, e: Committed) -> None:
    if e.proposal in d.state.committed:
        raise NotApplicable("commit", f"proposal {e.proposal!r} is already committed")
    again = rewritten(d.state, e.delta_f)  # a flat blackboard writes a second assignment of active work
    apply_forest_delta(d, e.delta_f, "commit", again)
    apply_blackboard_delta(d, e.delta_b, e.proposal, "commit", again)
    d.w("committed")[e.proposal] = d.state.version + 1
    if e.proposal in d.state.proposals:
        del d.w("proposals")[e.proposal]
    if e.repair is not None:
        rep = d.state.repairs.get(e.repair)
        if rep is None:
            raise NotApplicable("commit", f"unknown repair {e.repair!r}")
        d.w("repairs")[e.repair] = replace(rep, status=RepairStatus.REPAIRED)
    d.state.commits += 1
    d.state.progress_epoch = d.state.epoch


def apply_forest_delta(d: Draft, delta: ForestDelta, kind: str, again: frozenset[str] = frozenset()) -> None:
    """Insert, add edges, fire each change (a COMMIT of a node in `again` is not fired: it is already active)."""
    if delta.insert:
        d.insert(delta.insert, kind)
    if delta.add_preds:
        wn = d.w("nodes")
        for edge in delta.add_preds:
            node = d.node(edge.node, kind)
            d.node(edge.pred, kind)
            if edge.pred not in node.preds:
                wn[edge.node] = replace(node, preds=node.preds + (edge.pred,))
                d.add_successor(edge.pred, edge.node)
        _check_acyclic(wn, kind)
        d.refresh_ready()
    for ch in delta.changes:
        if not (ch.node in again and ch.trigger is Trigger.COMMIT):
            d.trigger(ch.node, ch.trigger, kind)


def _constraint_admitted(d: Draft, e: ConstraintAdmitted) -> None:
    if e.constraint.id in d.state.constraints:
        raise NotApplicable("constraint-admitted", f"constraint {e.constraint.id!r} already exists")
    d.w("constraints")[e.constraint.id] = e.constraint


def _constraint_changed(d: Draft, e: ConstraintChanged) -> None:
    change_constraint(d, e.id, e.status, "constraint-changed")


def _repair_scoped(d: Draft, e: RepairScoped) -> None:
    if e.repair in d.state.repairs:
        raise NotApplicable("repair-scoped", f"repair {e.repair!r} already exists")
    for n in e.scope:
        d.node(n, "repair-scoped")
    d.w("repairs")[e.repair] = RepairRecord(
        id=e.repair, epoch=e.epoch, disturbed=e.disturbed, units=e.units, scope=e.scope, boundary=e.boundary
    )


def _branch_blocked(d: Draft, e: BranchBlocked) -> None:
    rep = d.state.repairs.get(e.repair)
    if rep is None:
        raise NotApplicable("branch-blocked", f"unknown repair {e.repair!r}")
    for n in e.nodes:
        d.trigger(n, Trigger.BLOCK, "branch-blocked", e.reason)
    d.w("repairs")[e.repair] = replace(rep, status=RepairStatus.BLOCKED)


def _robot_lost(d: Draft, e: RobotLost) -> None:
    robot = d.state.robots.get(e.robot)
    if robot is None:
        raise NotApplicable("robot-lost", f"unknown robot {e.robot!r}")
    d.w("robots")[e.robot] = replace(robot, status=RobotStatus.LOST)


def _input_rejected(d: Draft, e: InputRejected) -> None:
    rej = d.w("inputs_rejected")
    key = e.reason.split(":", 1)[0]
    rej[key] = rej.get(key, 0) + 1


def _mission_ended(d: Draft, e: MissionEnded) -> None:
    d.state.ended = True
    d.state.tick = max(d.state.tick, e.tick)


_HANDLERS: dict[type, Any] = {
    EpochStarted: _epoch_started,
    EpochEnded: _epoch_ended,
    FeedbackRecorded: _feedback,
    NodeTransitioned: _node_transitioned,
    NodeGrounded: _node_grounded,
    ProposalReceived: _proposal_received,
    VerificationRecorded: _verification,
    Committed: _committed,
    ConstraintAdmitted: _constraint_admitted,
    ConstraintChanged: _constraint_changed,
    RepairScoped: _repair_scoped,
    BranchBlocked: _branch_blocked,
    RobotLost: _robot_lost,
    InputRejected: _input_rejected,
    MissionEnded: _mission_ended,
    AgentAnswered: lambda _d, _e: None,  # a record of what a source's model said: it changes no state
}


def evolve(state: State, event: Event) -> State:
    """The state after `event` (a new State; `state` is untouched). GovernorError if the event does not apply."""
    d = Draft(state)
    d.apply(event)
    return d.freeze()


def fold(state: State, events: Iterable[Event]) -> State:
    """evolve over a sequence of events, copying each dict at most once."""
    d = Draft(state)
    for e in events:
        d.apply(e)
    return d.freeze()


def initial_state() -> State:
    return State()
