"""The ledger file is a chunked, indexed MCAP: one chunk per append (zstd when big enough), which mcap's own readers
index, decompress and CRC-check."""

from __future__ import annotations

from pathlib import Path

import msgspec
from layout_check import check_chunked_layout
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from ledger import GENESIS_HASH, MCAPStore, Snapshot, open_ledger
from ledger.mcap.snapshots import KEY_EVERY
from ledger_samples import events


def _write(path: Path, split: bool) -> None:
    s = MCAPStore.create(path)
    s.put_snapshot(Snapshot(version=0, head_hash=GENESIS_HASH, state_digest="d0", state=msgspec.Raw(b"{}")))
    s.append(events(0, 3), GENESIS_HASH)
    if split:
        s.close()
        s = MCAPStore.open(path, mode="a")
    s.append(events(3, 1), s.head().hash)
    h = s.head()
    s.put_snapshot(Snapshot(version=4, head_hash=h.hash, state_digest="d4", state=msgspec.Raw(b'{"a":[1]}')))
    s.append(events(4, 5), h.hash)
    s.close()


def test_every_append_is_one_chunk_that_mcap_readers_index_and_decompress(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    _write(path, split=False)
    messages = check_chunked_layout(path)
    assert [m.channel_id for m in messages] == [2, 1, 1, 4, 1]  # the second snapshot is a delta
    with open(path, "rb") as f:
        kinds = [r.compression for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert kinds == ["", "", "", "", "zstd"]  # the five-event batch is big enough to compress


def test_a_big_batch_is_stored_compressed_and_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "big.mcap"
    with MCAPStore.create(path) as s:
        sealed = s.append(events(0, 500), GENESIS_HASH)
    assert path.stat().st_size < len(sealed.frame) / 3
    with MCAPStore.open(path) as s:
        assert list(s.read()) == list(sealed) and s.recovery.index_used
    check_chunked_layout(path)


def test_reopening_to_append_resumes_in_place_with_the_same_bytes(tmp_path: Path) -> None:
    _write(tmp_path / "once.mcap", split=False)
    _write(tmp_path / "twice.mcap", split=True)
    assert (tmp_path / "once.mcap").read_bytes() == (tmp_path / "twice.mcap").read_bytes()


def test_a_torn_tail_cut_by_an_append_reopen_is_kept_beside_the_ledger(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    _write(path, split=False)
    data = path.read_bytes()
    with open(path, "rb") as f:
        last_chunk = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)][-1]
    cut = data.index(last_chunk.data) + len(last_chunk.data) // 2  # inside the five-event batch from seq 4
    path.write_bytes(data[:cut])
    store, rec = open_ledger(path, "a")
    with store:
        assert rec.first_bad_seq == 4 and rec.reason is not None and "damaged bytes kept" in rec.reason
        assert store.head().count == 4
    kept = list(tmp_path.glob("l.mcap.damaged-*"))
    assert len(kept) == 1 and kept[0].read_bytes() == data[rec.damage_offset : cut]


def _snapshots(path: Path, n: int) -> list[Snapshot]:
    """A ledger with ``n`` snapshots of a growing state, one after each small batch."""
    put: list[Snapshot] = []
    with MCAPStore.create(path) as s:
        for i in range(n):
            s.append(events(i, 1), s.head().hash)
            h = s.head()
            state = msgspec.json.encode({"grid": list(range(2000)), "seen": list(range(i * 10))})
            put.append(Snapshot(version=h.count, head_hash=h.hash, state_digest=f"d{i}", state=msgspec.Raw(state)))
            s.put_snapshot(put[-1])
    return put


def test_most_snapshots_are_deltas_against_a_key_and_read_back_exactly(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    put = _snapshots(path, 2 * KEY_EVERY + 1)
    channels = [m.channel_id for m in check_chunked_layout(path) if m.channel_id != 1]
    assert channels == ([2] + [4] * (KEY_EVERY - 1)) * 2 + [2]
    full = sum(len(msgspec.json.encode(p)) for p in put)
    assert path.stat().st_size < full / 4
    for opened in (MCAPStore.open(path), open_ledger(path)[0]):
        with opened as s:
            got = [s.snapshot_at_or_before(p.version) for p in put]
            assert got == put and not s.recovery.snapshots_ignored


def test_a_delta_whose_key_is_damaged_is_a_lost_cache_not_damage(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    put = _snapshots(path, 3)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        key = next(r for r in StreamReader(f, emit_chunks=True).records
                   if isinstance(r, Chunk) and r.uncompressed_size > 4000)
    at = bytes(data).index(key.data) + len(key.data) // 2
    data[at] ^= 0x10
    path.write_bytes(bytes(data))
    store, rec = open_ledger(path)
    with store:
        assert store.head().count == 3 and rec.first_bad_seq is None
        assert store.snapshot_at_or_before(3) is None  # both deltas need the damaged key
        assert any("key" in note for note in rec.snapshots_ignored), rec.snapshots_ignored
    with MCAPStore.open(path) as fast:
        assert fast.snapshot_at_or_before(3) is None and len(list(fast.read())) == 3
        assert put[0].version == 1
