"""Rebuilding state at any version: snapshots are caches that must agree with the full fold, or be ignored."""

from __future__ import annotations

import hashlib

import msgspec
from hypothesis import given, settings
from hypothesis import strategies as st

from governor.fold.evolve import fold, initial_state
from governor.fold.ledger_fold import decode_envelope
from governor.state.state import state_digest
from ledger import MemoryStore, Snapshot
from replay.diff import diff_states
from replay.errors import VersionOutOfRange
from replay.provenance import node_history
from replay.rebuild import rebuild

from replay_support import write_mission


def _reference_digests(store: MemoryStore) -> list[str]:
    events = [decode_envelope(env) for env in store.read()]
    digests, state = [state_digest(initial_state())], initial_state()
    for e in events:
        state = fold(state, [e])
        digests.append(state_digest(state))
    return digests


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 1000), every=st.integers(3, 40))
def test_fold_with_snapshots_equals_fold_without_at_every_version(seed: int, every: int) -> None:
    store = MemoryStore()
    write_mission(store, nodes=15, robots=3, seed=seed, every=every, limit=150)
    assert store.snapshots(), "the journal wrote no snapshot"
    reference = _reference_digests(store)
    for v in range(store.head().count + 1):
        with_snap = rebuild(store, v)
        without = rebuild(store, v, use_snapshots=False)
        assert with_snap.valid and without.valid
        assert with_snap.state_digest == without.state_digest == reference[v]
        assert with_snap.version == v


def test_a_disagreeing_snapshot_is_ignored_and_reported(memory_mission) -> None:
    store = memory_mission.store
    good = rebuild(store, use_snapshots=False)
    newest = store.snapshot_at_or_before(store.head().count)
    assert newest is not None
    forged = msgspec.structs.replace(newest, state_digest="f" * 64)
    store.put_snapshot(forged)
    result = rebuild(store)
    assert result.state_digest == good.state_digest
    assert result.snapshot_used is not None and result.snapshot_used < newest.version
    assert any("disagrees" in note for note in result.snapshots_ignored)


def test_a_snapshot_whose_state_does_not_decode_is_ignored(memory_mission) -> None:
    store = memory_mission.store
    v = store.snapshots()[0][0]
    snap = store.snapshot_at_or_before(v)
    assert snap is not None
    bogus = b'{"version": "nonsense"}'
    store.put_snapshot(Snapshot(version=v, head_hash=snap.head_hash, state_digest=hashlib.sha256(bogus).hexdigest(),
                                state=msgspec.Raw(bogus)))
    result = rebuild(store, v)
    assert result.valid and result.snapshot_used is None
    assert result.state_digest == rebuild(store, v, use_snapshots=False).state_digest
    assert any("does not decode" in note for note in result.snapshots_ignored)


def test_a_version_out_of_range_is_refused(memory_mission) -> None:
    store = memory_mission.store
    for bad in (-1, store.head().count + 1):
        try:
            rebuild(store, bad)
        except VersionOutOfRange as err:
            assert str(store.head().count) in str(err)
        else:
            raise AssertionError("no error for an out-of-range version")


def test_provenance_lists_every_event_that_touched_a_node(memory_mission) -> None:
    store = memory_mission.store
    node = sorted(n for n, rec in memory_mission.state.board.tasks.items() if rec.proposal)[0]
    kinds = [h.kind for h in node_history(store, node)]
    assert kinds[0] == "mission-declared"
    for needed in ("proposal-received", "verification", "commit", "node-transitioned"):
        assert needed in kinds
    seqs = [h.seq for h in node_history(store, node)]
    assert seqs == sorted(seqs)


def test_diff_names_what_changed_between_versions(memory_mission) -> None:
    store = memory_mission.store
    a, b = rebuild(store, 10).state, rebuild(store, 60).state
    d = diff_states(a, b)
    assert d["scalars"]["version"] == [10, 60]
    changed = d.get("nodes", {}).get("changed", {})
    assert changed and all(old != new for old, new in changed.values())
    assert diff_states(a, a) == {"from": 10, "to": 10, "scalars": {}}
