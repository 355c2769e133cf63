"""The store contract: what every LedgerStore (memory and MCAP file) must do, told as one suite."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ledger import (
    GENESIS_HASH,
    HeadMismatch,
    InvalidEvent,
    LedgerError,
    LedgerStore,
    MCAPStore,
    MemoryStore,
    PendingEvent,
    decode_batch,
    encode_batch,
    Snapshot,
    verify_chain,
)

from ledger_samples import event, events


def _fill(store: LedgerStore, n: int, batch: int = 1) -> None:
    for i in range(0, n, batch):
        store.append(events(i, min(batch, n - i)), store.head().hash)


def test_an_empty_ledger_starts_at_genesis(store: LedgerStore) -> None:
    assert isinstance(store, LedgerStore)
    assert store.head().count == 0
    assert store.head().hash == GENESIS_HASH
    assert list(store.read()) == []


def test_appended_events_read_back_in_seq_order_with_a_valid_chain(store: LedgerStore) -> None:
    sealed = [*store.append(events(0, 3), GENESIS_HASH)]
    sealed += store.append(events(3, 2), sealed[-1].hash)
    assert [e.seq for e in sealed] == [0, 1, 2, 3, 4]
    back = list(store.read())
    assert back == sealed
    assert [bytes(e.payload) for e in back] == [ev.payload for ev in events(0, 5)]
    check = verify_chain(back)
    assert check.ok and check.valid_count == 5 and check.head_hash == store.head().hash
    assert store.head().count == 5


def test_a_stale_head_is_refused_and_leaves_the_store_untouched(store: LedgerStore) -> None:
    first = store.append(events(0, 2), GENESIS_HASH)
    before = (store.head(), list(store.read()))
    with pytest.raises(HeadMismatch) as info:
        store.append(events(2, 3), GENESIS_HASH)
    assert info.value.expected == GENESIS_HASH and info.value.actual == first[-1].hash
    assert (store.head(), list(store.read())) == before


def test_an_event_that_is_not_a_json_object_is_refused_before_anything_is_written(store: LedgerStore) -> None:
    store.append(events(0, 1), GENESIS_HASH)
    before = store.head()
    for bad in (b"[1]", b'{"a":', b' {"a":1}', b"not json"):
        with pytest.raises(InvalidEvent):
            store.append([event(1), PendingEvent("k", bad, 5)], before.hash)
    with pytest.raises(InvalidEvent):
        store.append([PendingEvent("k", b"{}", -1)], before.hash)
    assert store.head() == before


@pytest.mark.parametrize(("start", "stop"), [(0, None), (0, 10), (3, 7), (9, 10), (5, 5), (8, 3), (10, 20), (4, 99)])
def test_reads_are_half_open_ranges(store: LedgerStore, start: int, stop: int | None) -> None:
    _fill(store, 10, batch=3)
    expected = list(range(10))[start:stop]
    assert [e.seq for e in store.read(start, stop)] == expected


def test_reads_across_many_index_blocks(store: LedgerStore) -> None:
    _fill(store, 700, batch=7)
    full = list(store.read())
    for start, stop in [(0, 700), (255, 257), (256, 513), (511, 700), (699, 700)]:
        assert list(store.read(start, stop)) == full[start:stop]


def test_a_negative_range_is_an_error(store: LedgerStore) -> None:
    with pytest.raises(LedgerError):
        list(store.read(-1))


def _snap(store: LedgerStore, digest: str) -> Snapshot:
    head = store.head()
    state = msgspec.json.encode({"version": head.count, "nodes": ["a", "b"]})
    return Snapshot(version=head.count, head_hash=head.hash, state_digest=digest, state=msgspec.Raw(state))


def test_snapshots_round_trip_and_the_newest_at_or_before_is_found(store: LedgerStore) -> None:
    assert store.snapshot_at_or_before(100) is None
    s0 = _snap(store, "d0")
    store.put_snapshot(s0)
    _fill(store, 5)
    s5 = _snap(store, "d5")
    store.put_snapshot(s5)
    _fill(store, 3)
    assert store.snapshots() == [(0, "d0"), (5, "d5")]
    assert store.snapshot_at_or_before(4) == s0
    got = store.snapshot_at_or_before(7)
    assert got == s5 and got is not None and bytes(got.state) == bytes(s5.state)
    assert store.snapshot_at_or_before(5) == s5


def test_a_snapshot_that_does_not_match_the_chain_is_refused(store: LedgerStore) -> None:
    _fill(store, 3)
    with pytest.raises(LedgerError):
        store.put_snapshot(Snapshot(version=4, head_hash=GENESIS_HASH, state_digest="x", state=msgspec.Raw(b"{}")))
    with pytest.raises(LedgerError):
        store.put_snapshot(Snapshot(version=3, head_hash=GENESIS_HASH, state_digest="x", state=msgspec.Raw(b"{}")))
    h1 = list(store.read(0, 1))[0].hash
    store.put_snapshot(Snapshot(version=1, head_hash=h1, state_digest="x", state=msgspec.Raw(b"{}")))
    assert store.snapshots() == [(1, "x")]


def test_a_closed_store_refuses_appends(store: LedgerStore) -> None:
    store.close()
    with pytest.raises(LedgerError):
        store.append(events(0, 1), GENESIS_HASH)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=5), min_size=1, max_size=8))
def test_memory_and_file_stores_seal_identical_chains(tmp_path_factory: pytest.TempPathFactory,
                                                      batches: list[int]) -> None:
    path = tmp_path_factory.mktemp("h") / "l.mcap"
    mem, disk = MemoryStore(), MCAPStore.create(path)
    n = 0
    for b in batches:
        for s in (mem, disk):
            s.append(events(n, b), s.head().hash)
        n += b
    disk.close()
    with MCAPStore.open(path) as again:
        assert list(again.read()) == list(mem.read())


def test_a_file_ledger_reopens_and_continues(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        s.append(events(0, 4), GENESIS_HASH)
        s.put_snapshot(_snap(s, "d4"))
    with MCAPStore.open(path, mode="a") as s:
        assert s.head().count == 4
        s.append(events(4, 3), s.head().hash)
        s.append(events(7, 1), s.head().hash)
    with MCAPStore.open(path) as s:
        assert s.recovery.reason is None and s.recovery.index_used
        back = list(s.read())
        assert [e.seq for e in back] == list(range(8))
        assert verify_chain(back).ok
        assert s.snapshots() == [(4, "d4")]
    mem = MemoryStore()
    mem.append(events(0, 4), GENESIS_HASH)
    mem.append(events(4, 4), mem.head().hash)
    assert [e.hash for e in mem.read()] == [e.hash for e in back]


def test_a_read_only_file_store_refuses_writes(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    MCAPStore.create(path).close()
    with MCAPStore.open(path) as s, pytest.raises(LedgerError):
        s.append(events(0, 1), GENESIS_HASH)


def test_identical_inputs_write_byte_identical_files(tmp_path: Path) -> None:
    for name in ("a.mcap", "b.mcap"):
        with MCAPStore.create(tmp_path / name) as s:
            _fill(s, 20, batch=3)
            s.put_snapshot(_snap(s, "d"))
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_the_framed_batch_is_exactly_what_msgspec_encodes() -> None:
    from ledger.chain import seal_batch

    tricky = [PendingEvent('k"\\u00e9\n', b'{"a":"\\"}","b":[1,{"c":null}]}', 0), *events(1, 3),
              PendingEvent("x", b"{}", 2**64 - 1)]
    sealed = seal_batch(tricky, 41, "ab" * 32)
    assert sealed.frame == encode_batch(list(sealed))
    assert [e.seq for e in sealed] == [41, 42, 43, 44, 45]
    received = decode_batch(sealed.frame)
    assert received == sealed and encode_batch(received) is received.frame


def test_an_append_returns_the_bytes_the_store_framed(store: LedgerStore) -> None:
    first = store.append(events(0, 3), GENESIS_HASH)
    assert encode_batch(first) == encode_batch(list(store.read(0, 3)))
    assert list(decode_batch(encode_batch(first))) == list(store.read())


def test_a_file_ledger_has_one_writer_at_a_time(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as first:
        first.append(events(0, 1), GENESIS_HASH)
        with pytest.raises(LedgerError, match="open for writing elsewhere"):
            MCAPStore.open(path, mode="a")
        with MCAPStore.open(path) as reader:  # readers are never locked out
            assert reader.head().count == 1
    with MCAPStore.open(path, mode="a", fsync=True) as second:
        second.append(events(1, 1), second.head().hash)
        assert second.head().count == 2
