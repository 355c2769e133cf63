"""The belief planners the proposal sources share: a plan follows the known-blocked cells as they are now."""

from __future__ import annotations

import msgspec
import pytest

from governor.events import EpochStarted
from governor.fold.evolve import fold, initial_state
from governor.derive.frontier import frontier
from governor.state.state import State
from peers.sources.allocators import DartDag
from peers.convert import declare
from peers.sources.planning import BeliefPlanner, BlockedOnlyPlanner, attrs_of
from sim2d import generate


def declared(scenario: str) -> State:
    decl = declare(generate(scenario, 42), "test")
    return fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0, frontier=())])


@pytest.mark.parametrize("planner", [BlockedOnlyPlanner(), BeliefPlanner()], ids=["blocked-only", "belief"])
def test_a_plan_avoids_a_cell_that_blocked_while_another_cleared(planner: BeliefPlanner) -> None:
    s = declared("factory")
    p = DartDag().propose(s, frontier(s))[0]
    rid, attrs = p.coalition[0], attrs_of(s, p.delta_b.tasks[0].node)
    before = planner.claim(s, rid, attrs)
    assert before is not None and len(before.path) > 2
    newly, cleared = before.path[len(before.path) // 2], min(s.belief.blocked)
    blocked = {c: why for c, why in s.belief.blocked.items() if c != cleared} | {newly: "r@1"}
    after_state = msgspec.structs.replace(s, belief=msgspec.structs.replace(s.belief, blocked=blocked))
    assert len(after_state.belief.blocked) == len(s.belief.blocked)
    after = planner.claim(after_state, rid, attrs)
    assert after is None or newly not in after.path
    again = planner.claim(s, rid, attrs)
    assert again is not None and again.path == before.path
