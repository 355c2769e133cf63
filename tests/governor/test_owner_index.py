"""The index of who owns active work is carried from epoch to epoch: a robot that breaks (or is lost) later is
still found to own exactly the active work it owns, including work a commit or a repair gave it since."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from governor.cycle.owners import OwnerIndex
from governor.events import RepairScoped
from governor.model import NodeState, RobotStatus
from test_cycle import Run, _synthetic, bid, commits, of, report, two_trees

_ORIGINAL = OwnerIndex.active_of


@contextlib.contextmanager
def _checking() -> Iterator[list[int]]:
    """While inside, every active_of answer is compared with a scan of the task records; yields the call count."""
    calls = [0]

    def active_of(index, s, rid):  # type: ignore[no-untyped-def]
        truth = {t.node for t in s.board.tasks.values()
                 if rid in t.owner and s.forest.nodes[t.node].state in (NodeState.COMMITTED, NodeState.RUNNING)}
        got = _ORIGINAL(index, s, rid)
        assert got == truth
        calls[0] += 1
        return got

    OwnerIndex.active_of = active_of  # type: ignore[method-assign]
    try:
        yield calls
    finally:
        OwnerIndex.active_of = _ORIGINAL  # type: ignore[method-assign]


@pytest.fixture
def checked() -> Iterator[list[int]]:
    with _checking() as calls:
        yield calls


def test_work_committed_after_the_index_was_built_is_found_when_its_owner_breaks(checked: list[int]) -> None:
    run = Run(two_trees())
    s = run.open()
    ev = run.close(report(s, "r3", status=RobotStatus.BROKEN), report(s, "r1", bid(s, "a-r1", "a", "r1")))
    assert [c.proposal for c in commits(ev)] == ["a-r1"]
    assert run.cycle.owners.carried is not None  # built this epoch (r3 broke), carried to the next
    s = run.open()
    ev = run.close(report(s, "r1", status=RobotStatus.BROKEN))
    (scoped,) = of(ev, RepairScoped)
    assert scoped.disturbed == ("a",)
    assert checked[0] == 2


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 500), cut=st.integers(40, 160), picks=st.lists(st.integers(0, 1000), min_size=2,
                                                                            max_size=5))
def test_owners_stay_exact_across_epochs_of_breakdowns_and_repairs(seed: int, cut: int, picks: list[int]) -> None:
    with _checking() as calls:
        s0 = _synthetic(seed, cut)
        run = Run(s0)
        run.tick = s0.clock.tick
        for pick in picks:
            s = run.open()
            if s.clock.ended:
                break
            owners = sorted({o for t in s.board.tasks.values() if t.owner
                             and s.forest.nodes[t.node].state in (NodeState.COMMITTED, NodeState.RUNNING) for o in t.owner})
            robots = owners or sorted(s.board.robots)
            rid = robots[pick % len(robots)]
            if s.board.robots[rid].status == "lost":
                run.close()
                continue
            run.close(report(s, rid, status=RobotStatus.BROKEN))
        assert calls[0] >= 1
