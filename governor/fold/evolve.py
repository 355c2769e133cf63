"""The one transition function. `evolve(state, event) -> state` is the only way mission state changes; replay is a
fold of it over the ledger, and the live governor uses the same function.

No I/O, no clock, no randomness, no dependence on dict order. Each event type has one handler here that writes
the parts it changes through a `Draft` (governor.fold.draft: typed copy-on-write per part); the forest's
transitions live in governor.fold.forest_delta and a commit's ΔB in governor.fold.board_delta. An event that does
not apply (unknown node, illegal trigger, duplicate commit...) raises a GovernorError and the Draft must be
discarded; `evolve` and `fold` therefore never return a half-applied state. The first event of a ledger is folded
by `declare`, which turns the `Undeclared` genesis into a State; `apply` folds every later one."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, overload

import msgspec

from governor.errors import NotApplicable, UndeclaredMission
from governor.events import (
    AgentAnswered,
    BranchBlocked,
    ClearSeen,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    Forked,
    InputRejected,
    MissionDeclared,
    MissionEnded,
    NodeGrounded,
    NodeTransitioned,
    ObstacleSeen,
    ProposalReceived,
    RepairScoped,
    RobotLost,
    TerrainMeasured,
    VerificationRecorded,
    event_kind,
)
from governor.fold.board_delta import apply_blackboard_delta, change_constraint, rewritten
from governor.fold.draft import Draft
from governor.fold.forest_delta import apply_forest_delta, insert, refresh_ready, trigger
from governor.model import NodeSpec, NodeState, RepairStatus, RobotStatus, Trigger, is_diagnostic
from governor.proposals import ForestDelta
from governor.state.belief import observe_terrain, terrain_problem
from governor.state.state import Mission, RepairRecord, RobotRecord, State, Undeclared

replace = msgspec.structs.replace


def apply(d: Draft, event: Event) -> None:
    """Apply one event to the declared state `d` in place (raises GovernorError if it does not apply)."""
    s = d.state
    if isinstance(event, MissionDeclared):
        raise UndeclaredMission("mission-declared", "the mission is already declared")
    if s.clock.ended:
        raise NotApplicable(event_kind(event), "the mission has ended")
    handler = _HANDLERS.get(type(event))
    if handler is None:
        raise NotApplicable(event_kind(event), "no transition for this event type")
    handler(d, event)
    s.version += 1


def declare(genesis: Undeclared, event: Event) -> State:
    """The State the declaration makes of the undeclared ledger (UndeclaredMission for any other first event)."""
    if not isinstance(event, MissionDeclared):
        raise UndeclaredMission(event_kind(event), "no mission declared yet")
    mission = Mission(mission=event.mission, scenario=event.scenario, seed=event.seed, method=event.method,
                      params=event.params, blackboard=event.blackboard)
    d = Draft(State(mission=mission, version=genesis.version))
    _declare(d, event)
    d.state.version += 1
    return d.freeze()


def _declare(d: Draft, e: MissionDeclared) -> None:
    d.belief.part().world = e.world
    robots = d.board.robots()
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
    res = d.board.resources()
    for rs in e.resources:
        res[rs.id] = rs
    if e.world is not None:
        d.belief.blocked().update(dict.fromkeys(e.world.blocked, "declared"))
    # parents first, so that every child finds its parent
    by_id = {n.id: n for n in e.nodes}
    order = sorted(e.nodes, key=lambda sp: _depth(sp, by_id))
    insert(d, order, "mission-declared")
    cs = d.board.constraints()
    for c in e.constraints:
        cs[c.id] = c


def _depth(spec: NodeSpec, by_id: dict[str, NodeSpec]) -> int:
    depth, cur, guard = 0, spec, 0
    while cur.parent is not None and cur.parent in by_id and guard <= len(by_id):
        cur, depth, guard = by_id[cur.parent], depth + 1, guard + 1
    return depth


def _epoch_started(d: Draft, e: EpochStarted) -> None:
    s = d.state
    if e.epoch <= s.clock.epoch and s.books.epochs:
        raise NotApplicable("epoch-started", f"epoch {e.epoch} does not follow {s.clock.epoch}")
    s.clock = replace(s.clock, epoch=e.epoch, tick=e.tick, epoch_version=s.version + 1)
    d.books.part().epochs += 1
    if s.board.proposals:
        d.board.proposals().clear()


def _epoch_ended(d: Draft, e: EpochEnded) -> None:
    clock = d.state.clock
    if e.epoch != clock.epoch:
        raise NotApplicable("epoch-ended", f"epoch {e.epoch} is not the open epoch {clock.epoch}")
    d.state.clock = replace(clock, tick=e.tick)


def _feedback(d: Draft, e: FeedbackRecorded) -> None:
    robot = d.state.board.robots.get(e.robot)
    if robot is None:
        raise NotApplicable("feedback", f"unknown robot {e.robot!r}")
    status = RobotStatus.LOST if robot.status is RobotStatus.LOST else e.status
    d.board.robots()[e.robot] = replace(robot, x=e.x, y=e.y, energy=e.energy, status=status, tick=e.tick)
    if e.node is not None:
        task = d.state.board.tasks.get(e.node)
        if task is not None and e.robot in task.owner:
            d.board.tasks()[e.node] = replace(task, progress=e.progress)
    _observe(d, e)


def _observe(d: Draft, e: FeedbackRecorded) -> None:
    """The observations of one feedback into the world belief (blocked, sensed and terrain cells)."""
    seen = f"{e.robot}@{e.tick}"
    for ob in e.observations:
        if isinstance(ob, ObstacleSeen):
            d.belief.blocked().update(dict.fromkeys(ob.cells, seen))
        elif isinstance(ob, ClearSeen):
            if not d.state.belief.blocked.keys().isdisjoint(ob.cells):
                blocked = d.belief.blocked()
                for c in ob.cells:
                    blocked.pop(c, None)
            d.belief.sensed().update(dict.fromkeys(ob.cells, seen))
        elif isinstance(ob, TerrainMeasured):  # a measurement: the Kalman update of governor.state.belief, from the prior
            world = d.state.belief.world
            why = terrain_problem(world, ob)
            if why is not None or world is None:
                raise NotApplicable("feedback", why or "no world declared")
            observe_terrain(world, d.belief.cells(), ob)


def _node_transitioned(d: Draft, e: NodeTransitioned) -> None:
    trigger(d, e.node, e.trigger, "node-transitioned", e.reason)


def _node_grounded(d: Draft, e: NodeGrounded) -> None:
    if e.node not in d.state.forest.nodes and e.attrs is None:
        # an outcome revealed new work that no placeholder stood for: `node` names the revelation
        if not e.expansion:
            raise NotApplicable("node-grounded", f"unknown node {e.node!r} and nothing revealed")
        insert(d, e.expansion, "node-grounded", under=e.node)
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
        d.forest.nodes()[e.node] = replace(node, executable=False, expandable=False)
        del d.board.tasks()[e.node]
    else:
        d.forest.nodes()[e.node] = replace(node, attrs=e.attrs, expandable=False)
    if e.expansion:
        insert(d, e.expansion, "node-grounded", under=e.node)
    if e.add_preds:
        apply_forest_delta(d, ForestDelta(add_preds=e.add_preds), "node-grounded")  # refreshes every node
    else:
        refresh_ready(d, [d.state.forest.nodes[e.node]])  # grounding changes only the grounded node's own readiness


def _proposal_received(d: Draft, e: ProposalReceived) -> None:
    if e.proposal.id not in d.state.board.proposals:
        d.board.proposals()[e.proposal.id] = e.proposal


def _verification(d: Draft, e: VerificationRecorded) -> None:
    if e.nodes:
        ver = d.board.verifications()
        for n in e.nodes:
            ver[n] = e.verdict
    if not e.verdict.ok:
        rej = d.board.rejections()
        for pred in e.verdict.failed():
            rej[pred] = rej.get(pred, 0) + 1
        if e.verdict.proposal in d.state.board.proposals:
            del d.board.proposals()[e.verdict.proposal]


def _committed(d: Draft, e: Committed) -> None:
    if e.proposal in d.state.books.committed:
        raise NotApplicable("commit", f"proposal {e.proposal!r} is already committed")
    again = rewritten(d.state, e.delta_f)  # a flat blackboard writes a second assignment of active work
    apply_forest_delta(d, e.delta_f, "commit", again)
    apply_blackboard_delta(d, e.delta_b, e.proposal, "commit", again)
    d.books.committed()[e.proposal] = d.state.version + 1
    if e.proposal in d.state.board.proposals:
        del d.board.proposals()[e.proposal]
    if e.repair is not None:
        rep = d.state.books.repairs.get(e.repair)
        if rep is None:
            raise NotApplicable("commit", f"unknown repair {e.repair!r}")
        d.books.repairs()[e.repair] = replace(rep, status=RepairStatus.REPAIRED)
    books = d.books.part()
    books.commits += 1
    if any(ch.trigger is Trigger.COMMIT and not is_diagnostic(ch.node) for ch in e.delta_f.changes):
        books.progress_epoch = d.state.clock.epoch  # progress: mission work put in motion (or done: forest_delta)


def _constraint_admitted(d: Draft, e: ConstraintAdmitted) -> None:
    if e.constraint.id in d.state.board.constraints:
        raise NotApplicable("constraint-admitted", f"constraint {e.constraint.id!r} already exists")
    d.board.constraints()[e.constraint.id] = e.constraint


def _constraint_changed(d: Draft, e: ConstraintChanged) -> None:
    change_constraint(d, e.id, e.status, "constraint-changed")


def _repair_scoped(d: Draft, e: RepairScoped) -> None:
    if e.repair in d.state.books.repairs:
        raise NotApplicable("repair-scoped", f"repair {e.repair!r} already exists")
    for n in e.scope:
        d.node(n, "repair-scoped")
    d.books.repairs()[e.repair] = RepairRecord(
        id=e.repair, epoch=e.epoch, disturbed=e.disturbed, units=e.units, scope=e.scope, boundary=e.boundary
    )


def _branch_blocked(d: Draft, e: BranchBlocked) -> None:
    rep = d.state.books.repairs.get(e.repair)
    if rep is None:
        raise NotApplicable("branch-blocked", f"unknown repair {e.repair!r}")
    for n in e.nodes:
        trigger(d, n, Trigger.BLOCK, "branch-blocked", e.reason)
    d.books.repairs()[e.repair] = replace(rep, status=RepairStatus.BLOCKED)


def _robot_lost(d: Draft, e: RobotLost) -> None:
    robot = d.state.board.robots.get(e.robot)
    if robot is None:
        raise NotApplicable("robot-lost", f"unknown robot {e.robot!r}")
    d.board.robots()[e.robot] = replace(robot, status=RobotStatus.LOST)


def _input_rejected(d: Draft, e: InputRejected) -> None:
    rej = d.books.inputs_rejected()
    key = e.reason.split(":", 1)[0]
    rej[key] = rej.get(key, 0) + 1


def _mission_ended(d: Draft, e: MissionEnded) -> None:
    clock = d.state.clock
    d.state.clock = replace(clock, ended=True, tick=max(clock.tick, e.tick))


_HANDLERS: dict[type, Callable[[Draft, Any], None]] = {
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
    Forked: lambda _d, _e: None,  # where a fork leaves its original: the peers and the auditor read it, no state
}


def evolve(state: State | Undeclared, event: Event) -> State:
    """The state after `event` (a new State; `state` is untouched). GovernorError if the event does not apply."""
    if isinstance(state, Undeclared):
        return declare(state, event)
    d = Draft(state)
    apply(d, event)
    return d.freeze()


@overload
def fold(state: State, events: Iterable[Event]) -> State: ...


@overload
def fold(state: State | Undeclared, events: Iterable[Event]) -> State | Undeclared: ...


def fold(state: State | Undeclared, events: Iterable[Event]) -> State | Undeclared:
    """evolve over a sequence of events, copying each part and dict at most once (`state` itself if there are none)."""
    it = iter(events)
    if isinstance(state, Undeclared):
        first = next(it, None)
        if first is None:
            return state
        state = declare(state, first)
    d = Draft(state)
    for e in it:
        apply(d, e)
    return d.freeze()


def initial_state() -> Undeclared:
    """The state before any event: no mission declared."""
    return Undeclared()
