"""The single writer's journal: what it hands the bus is what the store wrote, and it refuses states that do not
belong to its store."""

from __future__ import annotations

import pytest

import synthetic
from governor import keyspace as keys
from governor.errors import GovernorError, InvalidKey, VersionMismatch
from governor.fold.evolve import evolve, initial_state
from governor.service.journal import Journal
from ledger import MCAPStore, MemoryStore, decode_batch, encode_batch


def test_a_commit_returns_the_batch_exactly_as_the_file_store_framed_it(tmp_path) -> None:
    with MCAPStore.create(tmp_path / "l.mcap") as store:
        j = Journal(store)
        batch = j.append([synthetic.declaration(nodes=6, robots=2, seed=3)], 0)
        assert encode_batch(batch) is batch.frame
        assert encode_batch(batch) == encode_batch(list(store.read()))
        assert list(decode_batch(batch.frame)) == list(store.read())


def test_the_journal_refuses_a_state_from_another_version() -> None:
    store = MemoryStore()
    declared = evolve(initial_state(), synthetic.declaration(nodes=6, robots=2, seed=3))
    with pytest.raises(VersionMismatch) as err:
        Journal(store, declared)
    assert (err.value.expected, err.value.actual) == (0, 1)
    j = Journal(store)
    with pytest.raises(GovernorError):
        j.commit([], declared, 0)
    assert store.head().count == 0


def test_a_bus_key_refuses_an_id_with_key_syntax() -> None:
    with pytest.raises(InvalidKey) as err:
        keys.ledger_key("m/*")
    assert err.value.name == "m/*"
    with pytest.raises(InvalidKey):
        keys.inbound_key("m", "r01", "telemetry")
