"""The stall rule counts progress, not commits: a source that commits a constraint or a diagnostic branch every
epoch, and the work on those diagnostic nodes, does not move the mission's last-progress epoch; an assignment of
mission work and its completion do. (A busy agent once kept a stalled Medium mission running to the epoch cap.)"""

from __future__ import annotations

import synthetic
from governor.events import Committed, EpochStarted, NodeTransitioned
from governor.fold.evolve import evolve, initial_state
from governor.model import (
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    NodeState,
    Trigger,
)
from governor.proposals import BlackboardDelta, ForestDelta, NodeChange, ProposalKind, TaskUpdate
from governor.state.state import State


def _declared() -> State:
    s = evolve(initial_state(), synthetic.declaration(nodes=12, robots=2, unknown=0.0, seed=3))
    assert isinstance(s, State)
    return s


def _epoch(s: State, epoch: int) -> State:
    return evolve(s, EpochStarted(epoch=epoch, tick=epoch * 10))


def _constraint(epoch: int, a: str, b: str) -> Committed:
    con = Constraint(id=f"agent.e{epoch}", type="preference", scope=ConstraintScope(nodes=(a, b)),
                     check="prefer not to overlap", source="agent", status=ConstraintStatus.VERIFIED_SOFT)
    return Committed(epoch=epoch, proposal=f"c{epoch}", proposal_kind=ProposalKind.CONSTRAINT, source="agent",
                     delta_b=BlackboardDelta(constraints_add=(con,)))


def _diagnose(s: State, epoch: int, near: str) -> tuple[Committed, str]:
    node = s.forest.nodes[near]
    assert node.attrs is not None and node.parent is not None
    did = f"diag.agent.e{epoch}.0"
    spec = NodeSpec(id=did, parent=node.parent, tree=node.tree, executable=True, contract=Contract(summary="look"),
                    attrs=Attributes(x=node.attrs.x, y=node.attrs.y, caps=(), work=1.0, energy=0.0))
    return Committed(epoch=epoch, proposal=f"d{epoch}", proposal_kind=ProposalKind.DIAGNOSE, source="agent",
                     delta_f=ForestDelta(insert=(spec,))), did


def _assign(epoch: int, node: str, robot: str) -> Committed:
    return Committed(epoch=epoch, proposal=f"a{epoch}-{node}", proposal_kind=ProposalKind.ASSIGN, source=robot,
                     coalition=(robot,), delta_f=ForestDelta(changes=(NodeChange(node=node, trigger=Trigger.COMMIT),)),
                     delta_b=BlackboardDelta(tasks=(TaskUpdate(node=node, owner=(robot,), start=epoch * 10,
                                                               end=epoch * 10 + 5),)))


def _ready(s: State) -> list[str]:
    return sorted(n.id for n in s.forest.nodes.values() if n.executable and n.state is NodeState.READY)


def test_constraints_and_diagnostic_work_are_activity_not_progress() -> None:
    s = _epoch(_declared(), 1)
    first, second = _ready(s)[:2]
    robot = sorted(s.board.robots)[0]
    s = evolve(s, _assign(1, first, robot))
    assert s.books.progress_epoch == 1  # the control: an assignment of mission work is progress
    for epoch in range(2, 8):  # every epoch: a constraint, a diagnostic branch, and that branch's work done
        s = _epoch(s, epoch)
        s = evolve(s, _constraint(epoch, first, second))
        commit, did = _diagnose(s, epoch, second)
        s = evolve(s, commit)
        s = evolve(s, _assign(epoch, did, sorted(s.board.robots)[1]))
        for trig in (Trigger.START, Trigger.COMPLETE):
            s = evolve(s, NodeTransitioned(node=did, trigger=trig, tick=epoch * 10 + 1, robot=sorted(s.board.robots)[1]))
        assert s.forest.nodes[did].state is NodeState.COMPLETED
    assert s.books.commits == 1 + 3 * 6
    assert s.books.progress_epoch == 1  # six epochs of commits, no progress
    s = _epoch(s, 8)
    for trig in (Trigger.START, Trigger.COMPLETE):
        s = evolve(s, NodeTransitioned(node=first, trigger=trig, tick=81, robot=robot))
    assert s.books.progress_epoch == 8  # mission work done is progress
