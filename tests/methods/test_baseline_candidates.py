"""Baselines compute their own candidates (docs/design.md rule 14): DART-DAG and LiP-LP from the dependency DAG, Greedy
and Random from all open work; none reads the governed frontier, the locks, the ECT or any admitted constraint.
Of the constraint table they see only the declared site schedule (mission specification every method receives,
see forestboard.app.methods). Two guards: a poisoned governed state (every resource locked, every node under a
protective hold, a verified-hard sensed hazard over the map, a bogus frontier) changes nothing they propose, and a
state that raises on reading those fields (and shows only the site notices of its constraints) is never read
there."""

from __future__ import annotations

from typing import Any

import msgspec
import pytest

from forestboard.app.methods import METHODS
from governor.gates.coarse import coarse_gate, coarse_gate_no_dep
from governor.events import EpochStarted
from governor.fold.evolve import fold, initial_state
from governor.derive.frontier import frontier
from governor.model import Constraint, ConstraintScope, ConstraintStatus, NodeState, site_notice
from governor.state.state import Lock, State
from peers.sources.allocators import DartDag, Greedy, LipLp, RandomAllocator, dag_ready, open_work, waiting
from peers.convert import declare
from sim2d import generate

_GOVERNED = frozenset({"locks", "ect", "frontier"})


def declared(scenario: str = "factory") -> State:
    decl = declare(generate(scenario, 42), "test")
    return fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0, frontier=())])


def allocators() -> list[Any]:
    return [DartDag(), LipLp(), Greedy(), RandomAllocator(5)]


def poisoned(s: State) -> State:
    """Every declared resource locked by a phantom node for ever, every node under a live protective hold."""
    locks = {r: (Lock(resource=r, node="phantom", holders=("nobody",), start=0, end=10**9),) for r in s.board.resources}
    hold = Constraint(id="poison-hold", type="keepout", scope=ConstraintScope(nodes=tuple(sorted(s.forest.nodes))),
                      guard="while-unresolved", check="hazard-at-site", source="r01",
                      status=ConstraintStatus.PROTECTIVE, safety_critical=True)
    hazard = Constraint(id="poison-hazard", type="keepout", scope=ConstraintScope(cells=tuple(range(0, 4000, 3))),
                        guard="while-unresolved", check="sensor-covers", source="r01",
                        status=ConstraintStatus.VERIFIED_HARD, safety_critical=True)
    notices = {cid: c for cid, c in s.board.constraints.items() if site_notice(c)}
    return msgspec.structs.replace(s, board=msgspec.structs.replace(s.board, locks=locks, constraints={**notices, "poison-hold": hold,
                                                                "poison-hazard": hazard}))


class Guarded:
    """A read-only view of a State (and of its blackboard) that fails the test on any read of governed-only state."""

    def __init__(self, s: Any) -> None:
        object.__setattr__(self, "_s", s)

    def __getattr__(self, name: str) -> Any:
        if name in _GOVERNED:
            raise AssertionError(f"a baseline read governed state: state.{name}")
        value = getattr(object.__getattribute__(self, "_s"), name)
        if name == "board":
            return Guarded(value)
        if name == "constraints":  # the declared site schedule only: no admitted constraint is visible
            return {cid: c for cid, c in value.items() if site_notice(c)}
        return value


def ids(props: list[Any]) -> list[tuple[str, tuple[str, ...], int | None, int | None]]:
    return [(p.id, p.coalition, p.delta_b.tasks[0].start, p.delta_b.tasks[0].end) for p in props]


@pytest.mark.parametrize("k", range(4))
def test_a_poisoned_frontier_locks_and_holds_change_nothing_a_baseline_proposes(k: int) -> None:
    s = declared()
    clean = ids(allocators()[k].propose(s, frontier(s)))
    assert clean
    bad = poisoned(s)
    assert frontier(bad) == ()  # the governed frontier is empty: every node is held, every resource taken
    assert ids(allocators()[k].propose(bad, ("no-such-node",))) == clean
    assert ids(allocators()[k].propose(bad, ())) == clean


@pytest.mark.parametrize("k", range(4))
def test_a_baseline_never_reads_locks_constraints_or_the_frontier(k: int) -> None:
    s = declared()
    want = ids(allocators()[k].propose(s, frontier(s)))
    assert ids(allocators()[k].propose(Guarded(s), ())) == want  # type: ignore[arg-type]


def test_the_guard_catches_a_reader_of_governed_state() -> None:
    with pytest.raises(AssertionError, match="read governed state"):
        frontier(Guarded(declared()))  # type: ignore[arg-type]


def test_dag_methods_take_the_dag_frontier_and_dep_n_methods_all_open_work() -> None:
    s = declared()
    dag, open_ = dag_ready(s), open_work(s)
    assert set(dag) < set(open_)
    assert all(waiting(s, n) for n in set(open_) - set(dag))
    assert set(dag) == {n for n in open_ if s.forest.nodes[n].state is NodeState.READY}
    assert any(waiting(s, n) for n in open_)
    for p in Greedy().propose(s, ()) + RandomAllocator(5).propose(s, ()):
        assert p.delta_b.tasks[0].node in open_
    for p in DartDag().propose(s, ()) + LipLp().propose(s, ()):
        assert p.delta_b.tasks[0].node in dag


def test_only_the_dag_methods_gate_checks_dependency() -> None:
    s = declared()
    early = [p for p in RandomAllocator(1).propose(s, ()) + Greedy().propose(s, ())
             if waiting(s, p.delta_b.tasks[0].node)]
    assert early
    for p in early:
        assert "dep" in coarse_gate(p, s).failed()
        assert "dep" not in coarse_gate_no_dep(p, s).failed()
    assert METHODS["dart-dag"].gate is coarse_gate and METHODS["lip-lp"].gate is coarse_gate
    assert METHODS["greedy"].gate is coarse_gate_no_dep and METHODS["random"].gate is coarse_gate_no_dep


def test_old_style_candidates_would_fail_the_poison_guard() -> None:
    """The guard can fail: a source that offers the governed frontier proposes nothing on the poisoned state."""

    class FrontierReader(DartDag):
        def candidates(self, state: State) -> list[str]:
            return list(frontier(state))

    s = declared()
    assert ids(FrontierReader().propose(s, ())) != ids(FrontierReader().propose(poisoned(s), ()))


def test_greedy_without_dependency_awareness_does_not_stall_on_work_the_forest_cannot_take(tmp_path) -> None:
    """Greedy proposes nodes still waiting on predecessors (Dep: N); a dispatch the forest did not take up is not
    repeated until some node completes, so the mission goes on (it stalled at 0 completion before)."""
    from forestboard.app.session import run_mission

    result = run_mission("factory", 42, "greedy", ledger=tmp_path / "g.mcap")
    assert result.metrics.safe_completion > 0.9
