"""A state's snapshot bytes (`state_bytes`, encoded directly) are exactly `governor.codec.canonical_state`'s (the
builtin tree, keys as strings, sorted) on the states of recorded missions: every event kind, repairs, a noisy
proposer's malformed proposals, measured, blocked and sensed cells."""

from __future__ import annotations

from pathlib import Path

import pytest

from forestboard.app.session import run_mission
from governor.codec import canonical_state
from governor.fold.evolve import evolve, initial_state
from governor.fold.ledger_fold import decode_envelope
from governor.state.state import State, decode_state, state_bytes, state_digest
from ledger import open_ledger


@pytest.mark.parametrize(("scenario", "method"), [("factory", "global-repair"), ("medium", "noisy-agent")])
def test_snapshot_bytes_are_the_canonical_ones(tmp_path: Path, scenario: str, method: str) -> None:
    res = run_mission(scenario, 42, method, peers="inproc", ledger=tmp_path / "m.mcap")
    store, _ = open_ledger(res.ledger)
    try:
        events = [decode_envelope(env) for env in store.read(0, store.head().count)]
    finally:
        store.close()
    state = initial_state()
    compared = 0
    for k, ev in enumerate(events):
        state = evolve(state, ev)
        if k % 40 == 0 or k == len(events) - 1:
            assert state_bytes(state) == canonical_state(state)
            compared += 1
    assert isinstance(state, State) and state.belief.cells and state.belief.blocked
    assert state_digest(state) == res.state_digest
    again = decode_state(state_bytes(state))  # decoded dicts are plain ones, keyed by int again
    assert state_bytes(again) == canonical_state(again) == canonical_state(state)
    assert compared > 50
