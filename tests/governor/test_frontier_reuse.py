"""The frontier is reused when it is asked again for the same forest, locks, constraints and resources at a tick
where no lock end and no protective expiry changes a comparison; otherwise it is recomputed. Either way the answer
is the one a fresh computation gives (no cache)."""

from __future__ import annotations

import msgspec
from hypothesis import given, settings
from hypothesis import strategies as st

from governor.derive import frontier as fr
from governor.derive.cache import Derived
from governor.events import MissionDeclared
from governor.fold.evolve import evolve, initial_state
from governor.model import (
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    ResourceSpec,
    RobotSpec,
)
from governor.state.state import Lock, State

replace = msgspec.structs.replace
ROBOT = RobotSpec(id="r0", caps=("lift",), power=1.0, capacity=100.0, reserve=10.0)


def _g(*resources: str) -> Attributes:
    return Attributes(x=0.0, y=0.0, caps=("lift",), work=5.0, resources=resources)


def _site() -> State:
    nodes = (
        NodeSpec(id="A", executable=False),
        NodeSpec(id="a1", parent="A", attrs=_g("ws0")),
        NodeSpec(id="a2", parent="A", attrs=_g("ws1"), contract=Contract(zones=("z1",))),
        NodeSpec(id="c", attrs=_g("ws0")),
        NodeSpec(id="d", attrs=_g()),
    )
    s = evolve(
        initial_state(),
        MissionDeclared(
            mission="m", scenario="hand", seed=0, method="test", nodes=nodes, robots=(ROBOT,),
            resources=(ResourceSpec(id="ws0"), ResourceSpec(id="ws1")),
        ),
    )
    locks = {
        "ws0": (Lock(resource="ws0", node="d", holders=("r0",), start=0, end=12),),
        "ws1": (Lock(resource="ws1", node="d", holders=("r0",), start=5, end=30),),
    }
    hold = Constraint(id="h", type="keepout", scope=ConstraintScope(zones=("z1",)), guard="g", check="c",
                      source="t", status=ConstraintStatus.PROTECTIVE, until=20)
    return replace(s, board=replace(s.board, locks=locks, constraints={"h": hold}))


def fresh(s: State) -> tuple[str, ...]:
    """The frontier computed without a cache."""
    return fr.frontier(s)


def test_a_tick_that_crosses_no_threshold_reuses_the_answer() -> None:
    cache = Derived()
    s = _site()
    first = fr.frontier(replace(s, clock=replace(s.clock, tick=1)), cache)
    again = replace(s, clock=replace(s.clock, tick=11))  # same dicts; the first lock ends at 12, the hold at 20
    assert fr.frontier(again, cache) is first
    assert first == fresh(again) == ("d",)


def test_crossing_a_lock_end_or_a_protective_expiry_recomputes() -> None:
    cache = Derived()
    s = _site()
    before = fr.frontier(replace(s, clock=replace(s.clock, tick=11)), cache)
    after_lock = fr.frontier(replace(s, clock=replace(s.clock, tick=12)), cache)  # ws0's lock has ended: c (and a1) are free
    assert before == ("d",)
    assert after_lock == fresh(replace(s, clock=replace(s.clock, tick=12))) == ("a1", "c", "d")
    assert fr.frontier(replace(s, clock=replace(s.clock, tick=25)), cache) == ("a1", "c", "d")  # the hold on z1 expired, ws1 still locked
    assert fr.frontier(replace(s, clock=replace(s.clock, tick=30)), cache) == ("a1", "a2", "c", "d")  # ws1's lock has ended too
    assert fr.frontier(replace(s, clock=replace(s.clock, tick=19)), cache) == ("a1", "c", "d")  # and back: the hold is live again


def test_another_dict_is_never_mistaken_for_the_cached_one() -> None:
    cache = Derived()
    s = _site()
    s = replace(s, clock=replace(s.clock, tick=1))
    fr.frontier(s, cache)
    unlocked = replace(s, board=replace(s.board, locks={}))
    assert fr.frontier(unlocked, cache) == fresh(unlocked)
    unheld = replace(s, board=replace(s.board, constraints={}))
    assert fr.frontier(unheld, cache) == fresh(unheld)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=40), min_size=1, max_size=12))
def test_any_sequence_of_ticks_gives_the_fresh_answer(ticks: list[int]) -> None:
    cache = Derived()
    s = _site()
    for t in ticks:
        at = replace(s, clock=replace(s.clock, tick=t))
        assert fr.frontier(at, cache) == fresh(at)
