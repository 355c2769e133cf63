"""The verifier's cost rows patched in place from the cells the fold wrote (governor.state.belief `Cells`,
governor.derive.cost_rows `CostRows`) hold exactly the rows a fresh build gives, on every state of a recorded mission,
judged in order, out of order and from a decoded (unrecorded) dict."""

from __future__ import annotations

import gc
import pickle
from pathlib import Path

import pytest

import governor.derive.cost_rows as cost_rows_module
from forestboard.app.session import run_mission
from governor.derive.cost_rows import cost_field, cost_rows
from governor.derive.cache import Derived
from governor.fold.evolve import evolve, initial_state
from governor.fold.ledger_fold import decode_envelope
from governor.state.belief import Cells, written_between
from governor.state.state import State, decode_state, state_bytes
from ledger import open_ledger


def _states(tmp_path: Path) -> list[State]:
    """Every state of a recorded Small 42 mission whose measured cells differ from the state before."""
    res = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "m.mcap")
    store, _ = open_ledger(res.ledger)
    try:
        events = [decode_envelope(env) for env in store.read(0, store.head().count)]
    finally:
        store.close()
    out: list[State] = []
    state = initial_state()
    for ev in events:
        state = evolve(state, ev)
        if isinstance(state, State) and state.belief.world is not None and (
                not out or state.belief.cells is not out[-1].belief.cells):
            out.append(state)
    return out


def _fresh(state: State, beta: float) -> tuple[list[float], list[float]]:
    field = cost_field(state, beta)
    return field[:, 0].tolist(), field[:, 1].tolist()


@pytest.fixture(scope="module")
def states(tmp_path_factory: pytest.TempPathFactory) -> list[State]:
    return _states(tmp_path_factory.mktemp("rows"))


def test_patched_rows_equal_fresh_rows_on_every_state_of_a_mission(states: list[State]) -> None:
    assert len(states) > 50  # the fleet measured cells in many feedbacks
    beta = states[0].mission.params.beta
    cache = Derived()
    recorded = 0
    for before, after in zip(states, states[1:]):
        recorded += written_between(before.belief.cells, after.belief.cells) is not None
        assert cost_rows(after, beta, cache) == _fresh(after, beta)
    assert recorded >= 0.9 * (len(states) - 1)  # the patch, not a comparison or a rebuild, did the work
    # out of order: back to an early state, then a late one, then a middle one (siblings of one anchor or not)
    for i in (3, len(states) - 1, len(states) // 2, 0, len(states) - 2):
        assert cost_rows(states[i], beta, cache) == _fresh(states[i], beta)


def test_a_decoded_state_records_nothing_and_is_compared_instead(states: list[State]) -> None:
    beta = states[0].mission.params.beta
    cache = Derived()
    mid = states[len(states) // 2]
    cost_rows(mid, beta, cache)
    decoded = decode_state(state_bytes(states[-1]))
    assert not isinstance(decoded.belief.cells, Cells)
    assert written_between(mid.belief.cells, decoded.belief.cells) is None
    assert cost_rows(decoded, beta, cache) == _fresh(decoded, beta)


def test_the_written_cells_are_what_the_patch_rests_on(states: list[State], monkeypatch: pytest.MonkeyPatch) -> None:
    """Control: with the fold's record emptied, the patched rows are visibly wrong."""
    beta = states[0].mission.params.beta
    monkeypatch.setattr(cost_rows_module, "written_between", lambda old, new: set())
    cache = Derived()
    cost_rows(states[0], beta, cache)
    assert any(cost_rows(s, beta, cache) != _fresh(s, beta) for s in states[1:])


def test_a_parent_is_held_weakly_and_siblings_meet_at_it() -> None:
    a = Cells.written_from({})
    b = Cells.written_from(a)
    b[1] = b[2] = object()  # type: ignore[assignment]
    b.written.update((1, 2))
    c = Cells.written_from(a)
    c.written.add(3)
    assert written_between(a, b) == {1, 2} and written_between(b, a) == {1, 2}
    assert written_between(b, c) == {1, 2, 3}  # siblings: both sides' writes since their common parent
    d = Cells.written_from(b)
    d.written.add(4)
    assert written_between(a, d) == {1, 2, 4}
    del b
    gc.collect()
    assert d.parent is not None and d.parent() is None
    assert written_between(a, d) is None  # the lineage is broken: only a comparison can tell


def test_measured_cells_pickle_as_the_plain_dict_they_are() -> None:
    a = Cells.written_from({})
    b = Cells.written_from(a)
    b[3] = "x"  # type: ignore[assignment]
    b.written.add(3)
    back = pickle.loads(pickle.dumps(b))
    assert type(back) is dict and back == {3: "x"}
