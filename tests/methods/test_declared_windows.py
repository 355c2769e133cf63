"""Baselines and the declared site schedule ("same information"): the shared coarse gate refuses a claimed path
through a declared window open at any tick of the proposal's interval, and the baselines' planner plans around
declared windows open at the planned start. Admitted temporary constraints (sensed hazards, holds) they still lack."""

from __future__ import annotations

import msgspec

from governor.gates.coarse import coarse_gate, coarse_gate_no_dep
from governor.derive.frontier import frontier
from governor.model import Constraint, ConstraintScope, ConstraintStatus
from governor.proposals import Proposal
from governor.state.state import State
from peers.sources.allocators import DartDag
from peers.sources.planning import BlockedOnlyPlanner, attrs_of
from governor.events import EpochStarted
from governor.fold.evolve import fold, initial_state
from peers.convert import declare
from sim2d import generate


def declared(scenario: str) -> State:
    return fold(initial_state(), [declare(generate(scenario, 42), "test"), EpochStarted(epoch=1, tick=0, frontier=())])


def _notice(cells: tuple[int, ...], since: int, until: int, *, check: str = "site-notice") -> Constraint:
    return Constraint(id="notice-test", type="keepout", scope=ConstraintScope(cells=cells), guard="window",
                      since=since, until=until, check=check, source="site-ops", status=ConstraintStatus.CANDIDATE)


def _with(s: State, *cons: Constraint, tick: int | None = None) -> State:
    return msgspec.structs.replace(s, board=msgspec.structs.replace(s.board, constraints={c.id: c for c in cons}), clock=msgspec.structs.replace(s.clock, tick=s.clock.tick if tick is None else tick))


def _proposal(s: State) -> tuple[Proposal, int]:
    p = DartDag().propose(s, frontier(s))[0]
    cell = p.claims[0].path[len(p.claims[0].path) // 2]
    return p, cell


def _res(p: Proposal, s: State) -> str:
    reasons = []
    for gate in (coarse_gate, coarse_gate_no_dep):
        res = next(c for c in gate(p, s).checks if c.predicate == "res")
        reasons.append("" if res.ok else res.reason)
    assert reasons[0] == reasons[1]
    return reasons[0]


def test_a_baseline_path_through_an_open_declared_window_is_refused_and_through_a_closed_one_is_not() -> None:
    s = declared("factory")
    p, cell = _proposal(s)
    start, end = p.delta_b.tasks[0].start, p.delta_b.tasks[0].end
    assert start is not None and end is not None and not _res(p, s)
    # open now
    assert "declared window notice-test" in _res(p, _with(s, _notice((cell,), 0, end + 100)))
    # opens while the work is still running: open at a tick of the proposal's interval
    assert "declared window" in _res(p, _with(s, _notice((cell,), end - 1, end + 100)))
    # closed over the whole interval: before it opens, or after it closed
    assert not _res(p, _with(s, _notice((cell,), end + 1, end + 100)))
    assert not _res(p, _with(s, _notice((cell,), 0, 5), tick=10))
    # a window over other cells, and a keepout that is not a declared site notice, are not the gate's
    assert not _res(p, _with(s, _notice((cell + 10_000,), 0, end + 100)))
    assert not _res(p, _with(s, _notice((cell,), 0, end + 100, check="hazard-at-site")))


def test_the_baselines_planner_plans_around_a_declared_window_open_at_the_planned_start() -> None:
    s = declared("factory")
    p, cell = _proposal(s)
    rid, attrs = p.coalition[0], attrs_of(s, p.delta_b.tasks[0].node)
    planner = BlockedOnlyPlanner()
    before = planner.claim(s, rid, attrs)
    assert before is not None and cell in before.path
    opened = planner.claim(_with(s, _notice((cell,), 0, 500)), rid, attrs)
    assert opened is None or cell not in opened.path
    later = planner.claim(_with(s, _notice((cell,), 400, 500)), rid, attrs)  # not open at the planned start
    assert later is not None and later.path == before.path


def test_declared_windows_reach_the_baselines_from_the_declaration() -> None:
    s = declared("medium")
    notices = [c for c in s.board.constraints.values() if c.check == "site-notice"]
    assert notices and all(c.source == "site-ops" and c.guard == "window" for c in notices)
