"""The ledger file is a chunked, indexed MCAP: one chunk per append (zstd when big enough), which mcap's own readers
index, decompress and CRC-check."""

from __future__ import annotations

from pathlib import Path

import msgspec
from layout_check import check_chunked_layout
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from ledger import GENESIS_HASH, MCAPStore, Snapshot, open_ledger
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
    assert [m.channel_id for m in messages] == [2, 1, 1, 2, 1]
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
