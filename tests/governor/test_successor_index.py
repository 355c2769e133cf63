"""The successor index a fold carries from draft to draft (governor.state.forest `Nodes.succ`) is exactly the one
a scan of the nodes builds, on every state of recorded missions, and a draft that adds edges never changes the
index of the state it started from."""

from __future__ import annotations

from pathlib import Path

import pytest

import governor.fold.forest_delta as forest_delta
from forestboard.app.session import run_mission
from governor.errors import GovernorError
from governor.fold.evolve import evolve, initial_state
from governor.fold.ledger_fold import decode_envelope
from governor.state.forest import Nodes
from governor.state.state import State
from ledger import open_ledger


def _events(tmp_path: Path, scenario: str) -> list[object]:
    res = run_mission(scenario, 42, "ours", peers="inproc", ledger=tmp_path / f"{scenario}.mcap")
    store, _ = open_ledger(res.ledger)
    try:
        return [decode_envelope(env) for env in store.read(0, store.head().count)]
    finally:
        store.close()


def _scan(nodes: dict[str, object]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for n in nodes.values():
        for p in n.preds:  # type: ignore[attr-defined]
            out.setdefault(p, set()).add(n.id)  # type: ignore[attr-defined]
    return out


def _carried(index: dict[str, list[str]]) -> dict[str, set[str]]:
    return {p: set(ids) for p, ids in index.items() if ids}


@pytest.fixture(scope="module")
def events(tmp_path_factory: pytest.TempPathFactory) -> list[object]:
    return _events(tmp_path_factory.mktemp("succ"), "small")


def _check_all(events: list[object]) -> int:
    state = initial_state()
    states: list[State] = []
    checked = 0
    for ev in events:
        state = evolve(state, ev)  # type: ignore[arg-type]
        if isinstance(state, State):
            states.append(state)
    for s in states:  # after the whole mission: no later draft changed an earlier state's index
        nodes = s.forest.nodes
        if isinstance(nodes, Nodes) and nodes.succ is not None:
            assert _carried(nodes.succ) == _scan(nodes)
            checked += 1
    return checked


def test_the_carried_index_is_the_scanned_one_on_every_state(events: list[object]) -> None:
    assert _check_all(events) > 100


def test_the_check_sees_a_missed_edge(events: list[object], monkeypatch: pytest.MonkeyPatch) -> None:
    """Control: a fold that forgets to record the edges it adds is visibly wrong: the index the check refuses, or a
    node made ready too early and a transition the fold then cannot apply."""
    real = forest_delta._add_successor

    def forgetful(d: object, wn: Nodes, pred: str, node_id: str) -> None:
        real(d, wn, pred, node_id)  # type: ignore[arg-type]
        if wn.succ is not None and pred in wn.succ:
            wn.succ[pred] = [i for i in wn.succ[pred] if i != node_id]

    monkeypatch.setattr(forest_delta, "_add_successor", forgetful)
    with pytest.raises((AssertionError, GovernorError)):
        _check_all(events)
