"""The ledger file is a plain unchunked MCAP: byte for byte what mcap's own Writer writes for the same records."""

from __future__ import annotations

from pathlib import Path

import msgspec
from mcap.records import Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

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


def test_the_file_is_what_the_mcap_writer_would_write(tmp_path: Path) -> None:
    ours, theirs = tmp_path / "ours.mcap", tmp_path / "theirs.mcap"
    _write(ours, split=False)
    with open(ours, "rb") as f:
        records = list(StreamReader(f).records)
    records = records[: next(i for i, r in enumerate(records) if type(r).__name__ == "DataEnd")]
    header = next(r for r in records if isinstance(r, Header))
    with open(theirs, "wb") as out:
        w = Writer(out, use_chunking=False, compression=CompressionType.NONE)
        w.start(profile=header.profile, library=header.library)
        for schema in (r for r in records if isinstance(r, Schema)):
            w.register_schema(schema.name, schema.encoding, schema.data)
        w.register_channel("/forestboard/ledger", "json", 1)
        w.register_channel("/forestboard/snapshot", "json", 2)
        for r in records:
            if isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata)
            elif isinstance(r, Message):
                w.add_message(r.channel_id, r.log_time, r.data, r.publish_time, r.sequence)
        w.finish()
    assert ours.read_bytes() == theirs.read_bytes()


def test_reopening_to_append_resumes_in_place_with_the_same_bytes(tmp_path: Path) -> None:
    _write(tmp_path / "once.mcap", split=False)
    _write(tmp_path / "twice.mcap", split=True)
    assert (tmp_path / "once.mcap").read_bytes() == (tmp_path / "twice.mcap").read_bytes()


def test_a_torn_tail_cut_by_an_append_reopen_is_kept_beside_the_ledger(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    _write(path, split=False)
    data = path.read_bytes()
    path.write_bytes(data[: data.index(b'"n6"')])
    store, rec = open_ledger(path, "a")
    with store:
        assert rec.first_bad_seq == 4 and rec.reason is not None and "damaged bytes kept" in rec.reason
        assert store.head().count == 4
    kept = list(tmp_path.glob("l.mcap.damaged-*"))
    assert len(kept) == 1 and kept[0].read_bytes() == data[rec.damage_offset : data.index(b'"n6"')]
