"""The one loop that reads a ledger: chain check, decode, evolve; the first bad envelope ends it, and the head it
reports is the last good one."""

from __future__ import annotations

import msgspec

from governor.fold.evolve import initial_state
from governor.fold.ledger_fold import EnvelopeReader, LedgerFold
from ledger import MemoryStore, PendingEvent
from replay.provenance import node_history
from replay.rebuild import rebuild

from replay_support import write_mission


def _with_a_stranger_at_the_end() -> tuple[MemoryStore, int]:
    store = MemoryStore()
    write_mission(store, nodes=12, robots=2, limit=60)
    good = store.head().count
    store.append([PendingEvent("teleported", b'{"kind":"teleported","robot":"r01"}', 0)], store.head().hash)
    return store, good


def test_an_undecodable_event_ends_the_fold_at_the_last_good_head() -> None:
    store, good = _with_a_stranger_at_the_end()
    envs = list(store.read())
    fold = LedgerFold(initial_state())
    assert not fold.run(envs)
    assert fold.failure is not None and fold.failure[0] == good
    assert (fold.version, fold.reader.head) == (good, envs[good - 1].hash)
    result = rebuild(store, use_snapshots=False)
    assert not result.valid and result.first_bad_seq == good
    assert (result.version, result.head_hash) == (good, envs[good - 1].hash)


def test_a_forged_link_is_refused_and_the_reader_can_go_on_from_its_head() -> None:
    store, good = _with_a_stranger_at_the_end()
    envs = list(store.read(0, good))
    forged = msgspec.structs.replace(envs[5], hash="0" * 64)
    reader = EnvelopeReader()
    seen = [env.seq for env, _ in reader.events([*envs[:5], forged, *envs[6:]], chunk=1)]
    assert seen == [0, 1, 2, 3, 4]
    assert reader.failure is not None and reader.failure[0] == 5 and reader.count == 5
    assert [env.seq for env, _ in reader.events(envs[5:])] == list(range(5, good))
    assert reader.failure is None and reader.head == envs[-1].hash


def test_provenance_stops_where_the_chain_stops() -> None:
    store, good = _with_a_stranger_at_the_end()
    history = node_history(store, sorted(rebuild(store, good).state.forest.nodes)[0])
    assert history and all(item.seq < good for item in history)
