"""The flat blackboard (the flat-BB ablation): no ownership or lock records that anything checks. A second
assignment of committed or running work is written by the fold, committed by the flat cycle and counted by the
auditor as a duplicate; the governed blackboard (ours) refuses the same proposal. The frontier a flat board shows
keeps committed work that has not started, and ignores locks."""

from __future__ import annotations

import msgspec
import pytest

from forestboard.app.methods import METHODS
from governor.gates.flat import flat_gate
from governor.cycle import EpochInputs
from governor.cycle.owners import OwnerIndex
from governor.errors import GovernorError
from governor.events import (
    Committed,
    EpochStarted,
    Event,
    FeedbackRecorded,
    MissionDeclared,
    NodeTransitioned,
    ClearSeen,
    VerificationRecorded,
)
from governor.fold.evolve import fold, initial_state
from governor.fold.board_delta import rewritten
from governor.derive.flatboard import board_view, open_to_bids, untaken
from governor.derive.frontier import frontier
from governor.service.journal import Journal
from governor.model import BlackboardMode, NodeState, RobotStatus, Trigger
from governor.proposals import NodeChange
from governor.proposals import Proposal
from governor.state.state import State
from governor.verify import verify
from ledger import MemoryStore
from peers.sources.allocators import DartDag
from peers.convert import declare
from replay.auditor.auditor import audit_ledger
from sim2d import generate

replace = msgspec.structs.replace
SCN = generate("factory", 42)


def declared(blackboard: BlackboardMode) -> MissionDeclared:
    return declare(SCN, "test", blackboard=blackboard)


def sensed(decl: MissionDeclared) -> FeedbackRecorded:
    """A robot's report that it saw every cell of the paths DART-DAG would claim at the start as free (so a
    claimed path crosses no unsurveyed ground)."""
    s = fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0, frontier=())])
    cells = sorted({c for p in DartDag().propose(s, frontier(s)) for cl in p.claims for c in cl.path})
    r = s.board.robots[min(s.board.robots)]
    return FeedbackRecorded(epoch=0, robot=r.id, tick=0, x=r.x, y=r.y, energy=r.energy,
                            observations=(ClearSeen(cells=tuple(cells)),))


def opened(blackboard: BlackboardMode) -> State:
    decl = declared(blackboard)
    return fold(initial_state(), [decl, sensed(decl), EpochStarted(epoch=1, tick=0, frontier=())])


def two_bids(s: State) -> tuple[Proposal, Proposal]:
    """Two assignments of one node to two robots, each valid under Ω on its own: a DART-DAG assignment, and its
    choice of another robot for the same node once the first is gone."""
    for first in DartDag().propose(s, frontier(s)):
        node = first.delta_b.tasks[0].node
        gone = replace(s, board=replace(s.board, robots={rid: replace(r, status=RobotStatus.LOST) if rid in first.coalition else r
                                  for rid, r in s.board.robots.items()}))
        for second in DartDag().propose(gone, frontier(gone)):
            if second.delta_b.tasks[0].node == node and verify(first, s).ok and verify(second, s).ok:
                assert set(first.coalition).isdisjoint(second.coalition)
                return first, second
    raise AssertionError("no two valid assignments of one node")


def committed(s: State, p: Proposal) -> Committed:
    return Committed(epoch=s.clock.epoch, proposal=p.id, proposal_kind=p.kind, source=p.source, coalition=p.coalition,
                     delta_f=p.delta_f, delta_b=p.delta_b, cost=p.cost, tick=s.clock.tick)


def test_a_governed_declaration_keeps_its_bytes_and_a_flat_one_says_so() -> None:
    governed = msgspec.json.encode(declared(BlackboardMode.GOVERNED))
    assert b'"blackboard"' not in governed
    flat = msgspec.json.encode(declared(BlackboardMode.FLAT))
    assert msgspec.json.decode(flat, type=MissionDeclared).blackboard is BlackboardMode.FLAT
    assert opened(BlackboardMode.FLAT).mission.blackboard is BlackboardMode.FLAT  # type: ignore[union-attr]
    with pytest.raises(msgspec.ValidationError):
        msgspec.json.decode(governed.replace(b'"kind":', b'"blackboard":"tidy","kind":'), type=MissionDeclared)


def test_the_flat_fold_writes_a_second_assignment_and_the_governed_fold_refuses_it() -> None:
    flat, governed = opened(BlackboardMode.FLAT), opened(BlackboardMode.GOVERNED)
    first, second = two_bids(flat)
    node = first.delta_b.tasks[0].node
    governed = fold(governed, [committed(governed, first)])
    with pytest.raises(GovernorError):
        fold(governed, [committed(governed, second)])
    flat = fold(flat, [committed(flat, first), committed(flat, second)])
    assert flat.forest.nodes[node].state is NodeState.COMMITTED
    assert flat.board.tasks[node].owner == first.coalition + second.coalition
    for rid in first.coalition + second.coalition:
        assert [e.node for e in flat.board.robots[rid].trace] == [node]
    flat = fold(flat, [NodeTransitioned(node=node, trigger=Trigger.START, tick=5, robot=second.coalition[0])])
    flat = fold(flat, [committed(flat, replace(second, id="third"))])  # running work is written again too
    assert flat.forest.nodes[node].state is NodeState.RUNNING
    flat = fold(flat, [NodeTransitioned(node=node, trigger=Trigger.COMPLETE, tick=9, robot=first.coalition[0])])
    assert flat.forest.nodes[node].state is NodeState.COMPLETED  # the first completion ends it for every owner
    assert not any(e.node == node for r in flat.board.robots.values() for e in r.trace)
    assert not any(lk.node == node for held in flat.board.locks.values() for lk in held)


def test_every_robot_written_onto_flat_work_owns_it_so_its_loss_disturbs_the_work() -> None:
    flat = opened(BlackboardMode.FLAT)
    first, second = two_bids(flat)
    node = first.delta_b.tasks[0].node
    flat = fold(flat, [committed(flat, first), committed(flat, second)])
    for rid in first.coalition + second.coalition:
        assert OwnerIndex().active_of(flat, rid) == {node}


def test_the_flat_gate_takes_the_second_assignment_and_omega_refuses_it() -> None:
    flat, governed = opened(BlackboardMode.FLAT), opened(BlackboardMode.GOVERNED)
    first, second = two_bids(flat)
    flat = fold(flat, [committed(flat, first)])
    governed = fold(governed, [committed(governed, first)])
    assert flat_gate(second, flat).ok
    assert "dep" in verify(second, governed).failed()


def test_a_flat_board_shows_committed_work_not_started_and_no_locks() -> None:
    flat = opened(BlackboardMode.FLAT)
    first, second = two_bids(flat)
    node = first.delta_b.tasks[0].node
    flat = fold(flat, [committed(flat, first)])
    assert node not in frontier(flat)
    assert node in frontier(open_to_bids(flat))
    view = board_view(flat)
    assert view.board.locks == {} and not any(r.trace for r in view.board.robots.values())
    assert view.forest.nodes[node].state is NodeState.COMMITTED  # only the nodes a proposal commits again are untaken
    assert rewritten(flat, second.delta_f) == {node}
    assert untaken(view, {node}).forest.nodes[node].state is NodeState.READY
    started = fold(flat, [NodeTransitioned(node=node, trigger=Trigger.START, tick=5, robot=first.coalition[0])])
    assert node not in frontier(open_to_bids(started))  # a robot is working on it
    assert rewritten(started, second.delta_f) == {node}  # ... but a bid made before that is still written
    release_then_commit = replace(second.delta_f, changes=(NodeChange(node=node, trigger=Trigger.RELEASE),)
                                  + second.delta_f.changes)
    assert rewritten(flat, release_then_commit) == set()  # a reassignment, not a second assignment
    assert rewritten(fold(opened(BlackboardMode.GOVERNED), [committed(opened(BlackboardMode.GOVERNED), first)]), second.delta_f) == set()


def run_epoch(method: str) -> tuple[list[Event], MemoryStore]:
    """One decision epoch of `method` on the factory, given both bids; the ledger it writes."""
    decl = declared(METHODS[method].policy.blackboard)
    store = MemoryStore()
    journal = Journal(store, snapshot_every=0)
    journal.append([decl, sensed(decl)], 0)
    cycle = METHODS[method].cycle(42)
    events, state = cycle.open_epoch(journal.state, 0)
    journal.append(events, 0)
    first, second = two_bids(state)
    events, state = cycle.close_epoch(state, EpochInputs(proposals=(first, second)))
    journal.append(events, 0)
    return events, store


def test_flat_bb_commits_the_duplicate_the_auditor_counts_it_and_ours_refuses_it() -> None:
    flat_events, flat_ledger = run_epoch("flat-bb")
    ours_events, ours_ledger = run_epoch("ours")
    first, second = two_bids(opened(BlackboardMode.FLAT))
    flat_commits = {e.proposal for e in flat_events if isinstance(e, Committed)}
    ours_commits = {e.proposal for e in ours_events if isinstance(e, Committed)}
    assert {first.id, second.id} <= flat_commits
    assert len({first.id, second.id} & ours_commits) == 1
    refused = [e.verdict for e in ours_events if isinstance(e, VerificationRecorded)
               and e.verdict.proposal in (first.id, second.id) and not e.verdict.ok]
    assert len(refused) == 1 and "dep" in refused[0].failed()
    node = first.delta_b.tasks[0].node
    flat_audit, ours_audit = audit_ledger(flat_ledger), audit_ledger(ours_ledger)
    # (the claimed paths cross ground reported free, so truth may also find them invalid: not what is counted here)
    assert flat_audit.valid and flat_audit.duplicates == 1 and flat_audit.per_node[node].count("duplicate") == 1
    assert ours_audit.valid and ours_audit.duplicates == 0 and "duplicate" not in ours_audit.per_node.get(node, [])
