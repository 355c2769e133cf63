"""Ω_res and the declared site schedule: a window is admitted as a hard keepout only when it opens, so the belief
map does not forbid it before; a claimed path that crosses a declared window open at some tick from now to the
entry's end is still refused (a robot set off now may be on the path when the window opens), and one whose
window has closed, or lies elsewhere, is not. The same rule as the baselines' coarse gate."""

from __future__ import annotations

import msgspec

from governor.events import EpochStarted
from governor.fold.evolve import fold, initial_state
from governor.model import Constraint, ConstraintScope, ConstraintStatus
from governor.proposals import Proposal
from governor.state.state import State
from governor.verify import verify
from peers.sources.allocators import Greedy, available, open_work
from peers.convert import declare
from sim2d import generate


def _state() -> State:
    return fold(initial_state(), [declare(generate("factory", 42), "test"), EpochStarted(epoch=1, tick=0, frontier=())])


def _notice(cells: tuple[int, ...], since: int, until: int, *, check: str = "site-notice") -> Constraint:
    return Constraint(id="notice-test", type="keepout", scope=ConstraintScope(cells=cells), guard="window",
                      since=since, until=until, check=check, source="site-ops", status=ConstraintStatus.CANDIDATE)


def _with(s: State, con: Constraint, tick: int | None = None) -> State:
    return msgspec.structs.replace(s, board=msgspec.structs.replace(s.board, constraints={con.id: con}), clock=msgspec.structs.replace(s.clock, tick=s.clock.tick if tick is None else tick))


def _res(p: Proposal, s: State) -> str:
    check = next(c for c in verify(p, s).checks if c.predicate == "res")
    return "" if check.ok else check.reason


def test_a_path_through_a_declared_window_that_opens_before_the_entry_ends_is_refused() -> None:
    s = _state()
    # a proposal Ω_res passes as it stands (a path over known ground)
    p = next(x for x in Greedy().priced(s, open_work(s), available(s))
             if x.delta_b.trace_add and len(x.delta_b.trace_add[0].entry.path) > 2 and not _res(x, s))
    entry = p.delta_b.trace_add[0].entry
    cell = entry.path[len(entry.path) // 2]
    assert "declared site window notice-test" in _res(p, _with(s, _notice((cell,), entry.end - 1, entry.end + 100)))
    assert "declared site window" in _res(p, _with(s, _notice((cell,), 0, entry.end + 100)))
    assert not _res(p, _with(s, _notice((cell,), entry.end + 1, entry.end + 100)))  # opens after the entry
    assert not _res(p, _with(s, _notice((cell,), 0, 5), tick=10))  # closed before now
    assert not _res(p, _with(s, _notice((cell + 10_000,), 0, entry.end + 100)))  # elsewhere
    assert not _res(p, _with(s, _notice((cell,), 0, entry.end + 100, check="hazard-at-site")))  # not the schedule
