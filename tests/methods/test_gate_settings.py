"""How coarse the baselines' gate is: the `interval` setting (the registered baselines) judges declared windows and
locks over the proposal's whole predicted interval, `instant` at the proposal's tick only, `none` commits the
allocator's output unchecked. Each refusal has its control: the same proposal under the weaker setting passes."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from forestboard.app.methods import METHODS, gate_variant, method, split_gate
from forestboard.app.session import run_mission
from forestboard.errors import UserError
from forestboard.app.mission import method_or_error
from governor.derive.frontier import frontier
from governor.events import Committed, EpochStarted
from governor.fold.evolve import fold, initial_state
from governor.gates.coarse import (
    accept_all, coarse_gate, coarse_gate_instant, coarse_gate_no_dep, coarse_gate_no_dep_instant,
)
from governor.model import Constraint, ConstraintScope, ConstraintStatus
from governor.proposals import LockGrant, Proposal
from governor.state.state import State
from peers.convert import declare
from peers.sources.allocators import DartDag, LipLp
from sim2d import generate


def declared() -> State:
    return fold(initial_state(), [declare(generate("factory", 42), "test"), EpochStarted(epoch=1, tick=0, frontier=())])


def _res(gate: object, p: Proposal, s: State) -> str:
    v = gate(p, s)  # type: ignore[operator]
    res = next(c for c in v.checks if c.predicate == "res")
    return "" if res.ok else str(res.reason)


def _window(s: State, cell: int, since: int, until: int) -> State:
    c = Constraint(id="notice-test", type="keepout", scope=ConstraintScope(cells=(cell,)), guard="window",
                   since=since, until=until, check="site-notice", source="site-ops", status=ConstraintStatus.CANDIDATE)
    return msgspec.structs.replace(s, board=msgspec.structs.replace(s.board, constraints={c.id: c}))


def test_a_window_opening_during_the_interval_is_refused_by_interval_and_passed_by_instant() -> None:
    s = declared()
    p = DartDag().propose(s, frontier(s))[0]
    cell, end = p.claims[0].path[len(p.claims[0].path) // 2], p.delta_b.tasks[0].end
    assert end is not None and end > s.clock.tick + 1
    later = _window(s, cell, end - 1, end + 100)  # opens while the work still runs
    for interval, instant in ((coarse_gate, coarse_gate_instant), (coarse_gate_no_dep, coarse_gate_no_dep_instant)):
        assert "declared window" in _res(interval, p, later)
        assert _res(instant, p, later) == ""
        now = _window(s, cell, 0, end + 100)  # open at the proposal's tick: both refuse
        assert "declared window" in _res(interval, p, now) and "declared window" in _res(instant, p, now)
    assert _res(coarse_gate_instant, p, s) == "" and _res(coarse_gate, p, s) == ""


def _locked(s: State, p: Proposal, resource: str, start: int, end: int) -> State:
    """`s` after `p` was committed with a lock on `resource` over [start, end)."""
    task = p.delta_b.tasks[0]
    grant = LockGrant(resource=resource, node=task.node, holders=p.coalition, start=start, end=end)
    dB = msgspec.structs.replace(p.delta_b, tasks=(msgspec.structs.replace(task, reservation=(resource,)),),
                                 locks_add=(grant,))
    return fold(s, [Committed(epoch=s.clock.epoch, proposal=p.id, proposal_kind=p.kind, source=p.source,
                              coalition=p.coalition, delta_f=p.delta_f, delta_b=dB, cost=p.cost, tick=s.clock.tick)])


def _needing(p: Proposal, resource: str, start: int, end: int) -> Proposal:
    task = p.delta_b.tasks[0]
    return msgspec.structs.replace(p, delta_b=msgspec.structs.replace(p.delta_b, tasks=(
        msgspec.structs.replace(task, reservation=(resource,), start=start, end=end),)))


def test_a_lock_held_later_in_the_interval_is_refused_by_interval_and_passed_by_instant() -> None:
    s = declared()
    first, second = LipLp().propose(s, frontier(s))[:2]
    resource = sorted(r for r, spec in s.board.resources.items() if not spec.shareable)[0]
    tick = s.clock.tick
    later = _locked(s, first, resource, tick + 50, tick + 100)
    wants = _needing(second, resource, tick + 10, tick + 60)
    assert "lock" in _res(coarse_gate, wants, later)
    assert _res(coarse_gate_instant, wants, later) == ""
    held_now = _locked(s, first, resource, tick, tick + 100)
    assert "lock" in _res(coarse_gate, wants, held_now) and "lock" in _res(coarse_gate_instant, wants, held_now)
    assert coarse_gate(wants, s).ok and coarse_gate_instant(wants, s).ok  # no lock at all: nothing to refuse
    assert accept_all(wants, held_now).ok


def test_the_gate_variants_are_built_by_name_and_not_registered() -> None:
    assert split_gate("greedy-gate-instant") == ("greedy", "instant")
    assert split_gate("greedy") == ("greedy", "interval") and split_gate("ours-gate-none") == ("ours-gate-none",
                                                                                                 "interval")
    assert gate_variant("lip-lp", "interval") == "lip-lp" and gate_variant("lip-lp", "none") == "lip-lp-gate-none"
    assert method("dart-dag-gate-instant").gate is coarse_gate_instant
    assert method("greedy-gate-instant").gate is coarse_gate_no_dep_instant
    assert method("random-gate-none").gate is accept_all
    assert method("greedy") is METHODS["greedy"]
    assert not any("-gate-" in m for m in METHODS)
    with pytest.raises(UserError, match="unknown method"):
        method_or_error("ours-gate-instant")


@pytest.mark.timeout(240)
def test_a_mission_runs_under_each_gate_setting_and_records_its_name(tmp_path: Path) -> None:
    heads = {}
    for name in ("greedy", "greedy-gate-instant", "greedy-gate-none"):
        r = run_mission("factory", 42, name, ledger=tmp_path / f"{name}.mcap")
        assert r.metrics.method == name
        heads[name] = r.head_hash
    assert len(set(heads.values())) == 3  # the declared method name alone makes each ledger its own
