"""A damaged ledger file yields exactly its longest chain-valid prefix, says where the damage is, and nothing else."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from ledger import (
    GENESIS_HASH,
    CorruptLedger,
    Envelope,
    LedgerError,
    LedgerFileMissing,
    MCAPStore,
    NotALedger,
    Snapshot,
    open_ledger,
    verify_chain,
)
from ledger_samples import events


def _small_ledger(path: Path) -> list[Envelope]:
    with MCAPStore.create(path) as s:
        sealed = [*s.append(events(0, 3), GENESIS_HASH)]
        for i in range(3, 10):
            sealed += s.append(events(i, 1), s.head().hash)
            if i == 5:
                h = s.head()
                s.put_snapshot(Snapshot(version=h.count, head_hash=h.hash, state_digest="d6",
                                        state=msgspec.Raw(b'{"v":6}')))
    return sealed


@pytest.fixture
def original(tmp_path: Path) -> tuple[bytes, list[Envelope]]:
    path = tmp_path / "orig.mcap"
    sealed = _small_ledger(path)
    return path.read_bytes(), sealed


def _recover(path: Path, data: bytes, mode: str = "r") -> tuple[list[Envelope], object] | None:
    path.write_bytes(data)
    try:
        store, rec = open_ledger(path, mode)  # type: ignore[arg-type]
    except (CorruptLedger, NotALedger):
        return None
    with store:
        got = list(store.read())
        assert store.head().count == rec.intact_events == len(got)
    return got, rec


def _assert_valid_prefix(got: list[Envelope], sealed: list[Envelope]) -> None:
    assert got == sealed[: len(got)]
    check = verify_chain(got)
    assert check.ok and check.valid_count == len(got)


def test_the_intact_file_opens_clean_both_ways(tmp_path: Path, original: tuple[bytes, list[Envelope]]) -> None:
    data, sealed = original
    got = _recover(tmp_path / "x.mcap", data)
    assert got is not None and got[0] == sealed
    assert got[1].reason is None  # type: ignore[attr-defined]
    with MCAPStore.open(tmp_path / "x.mcap") as s:
        assert s.recovery.index_used and list(s.read()) == sealed


def test_truncation_at_every_byte_offset_yields_a_valid_prefix_and_reports_damage(
    tmp_path: Path, original: tuple[bytes, list[Envelope]]
) -> None:
    data, sealed = original
    path = tmp_path / "cut.mcap"
    seen_counts = set()
    for cut in range(len(data)):
        result = _recover(path, data[:cut])
        if result is None:
            continue
        got, rec = result
        _assert_valid_prefix(got, sealed)
        assert rec.reason is not None and rec.damage_offset is not None  # type: ignore[attr-defined]
        assert rec.damage_offset <= cut  # type: ignore[attr-defined]
        seen_counts.add(len(got))
    assert seen_counts == {0} | set(range(3, len(sealed) + 1))  # the first batch of three is atomic


def test_a_torn_file_reopened_for_append_keeps_its_prefix_and_continues(
    tmp_path: Path, original: tuple[bytes, list[Envelope]]
) -> None:
    data, sealed = original
    path = tmp_path / "torn.mcap"
    for cut in range(len(data) // 3, len(data), 37):
        path.write_bytes(data[:cut])
        try:
            store, rec = open_ledger(path, "a")
        except CorruptLedger:
            continue
        with store:
            n = store.head().count
            store.append(events(n, 2), store.head().hash)
        with MCAPStore.open(path) as again:
            got = list(again.read())
            assert again.recovery.reason is None
        assert got[:n] == sealed[:n] and len(got) == n + 2 and verify_chain(got).ok


def test_single_bit_flips_never_return_a_corrupt_event(tmp_path: Path, original: tuple[bytes, list[Envelope]]) -> None:
    data, sealed = original
    path = tmp_path / "flip.mcap"
    first_message = data.index(b'{"events"') - 31
    data_end = data.rindex(b"forestboard.ledger_index") - 13
    for offset in range(0, len(data)):
        for bit in (offset % 8,):
            flipped = bytearray(data)
            flipped[offset] ^= 1 << bit
            result = _recover(path, bytes(flipped))
            if result is None:
                continue
            got, rec = result
            _assert_valid_prefix(got, sealed)
            if first_message <= offset < data_end and b'"v":6' not in data[offset - 30 : offset + 1]:
                assert rec.reason is not None or len(got) == len(sealed)  # type: ignore[attr-defined]
            _assert_fast_path_never_vouches_for_corruption(path, sealed)


def _assert_fast_path_never_vouches_for_corruption(path: Path, sealed: list[Envelope]) -> None:
    read: list[Envelope] = []
    try:
        with MCAPStore.open(path) as s:
            for env in s.read():
                read.append(env)
    except LedgerError:
        pass
    check = verify_chain(read)
    _assert_valid_prefix(read[: check.valid_count], sealed)


def test_a_flip_inside_an_event_cuts_the_prefix_before_that_event(
    tmp_path: Path, original: tuple[bytes, list[Envelope]]
) -> None:
    data, sealed = original
    at = data.index(b'"n7"') + 1
    flipped = bytearray(data)
    flipped[at] ^= 0x01
    result = _recover(tmp_path / "f.mcap", bytes(flipped))
    assert result is not None
    got, rec = result
    assert [e.seq for e in got] == list(range(7))
    assert rec.first_bad_seq == 7 and rec.damage_offset is not None and rec.damage_offset < at  # type: ignore
    with MCAPStore.open(tmp_path / "f.mcap") as fast:  # through the summary: hashes are checked by the reader
        check = verify_chain(fast.read())
    assert not check.ok and check.first_bad_seq == 7 and check.valid_count == 7
    (tmp_path / "f.mcap").write_bytes(bytes(flipped[: data.rindex(b"forestboard.ledger_index") - 13]))
    with pytest.raises(CorruptLedger) as info:
        MCAPStore.open(tmp_path / "f.mcap").close()
    assert info.value.recovery.first_bad_seq == 7 and "\n" not in str(info.value)


def test_an_undecodable_snapshot_is_skipped_and_listed(tmp_path: Path, original: tuple[bytes, list[Envelope]]) -> None:
    data, sealed = original
    at = data.index(b'"v":6') + 3
    broken = bytearray(data)
    broken[at] = ord("#")
    result = _recover(tmp_path / "s.mcap", bytes(broken))
    assert result is not None
    got, rec = result
    assert got == sealed
    assert len(rec.snapshots_ignored) == 1  # type: ignore[attr-defined]
    with MCAPStore.open(tmp_path / "s.mcap") as s:
        assert s.recovery.index_used
        assert s.snapshot_at_or_before(9) is None
        assert len(s.recovery.snapshots_ignored) == 1


def test_a_file_that_is_not_mcap_is_reported_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("robot r1 reached n4\n")
    for opener in (lambda: open_ledger(path), lambda: MCAPStore.open(path), lambda: MCAPStore.open(path, "a")):
        with pytest.raises(NotALedger) as info:
            opener()
        assert "\n" not in str(info.value) and "not an MCAP file" in str(info.value)
    path.write_bytes(b"")
    with pytest.raises(NotALedger):
        open_ledger(path)
    with pytest.raises(NotALedger, match="not a regular file"):
        open_ledger(tmp_path)


def test_an_mcap_that_is_not_a_ledger_is_reported_in_one_line(tmp_path: Path) -> None:
    from mcap.writer import Writer  # the plain library, as another tool would write

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel("/camera", "json", w.register_schema("x", "jsonschema", b"{}"))
        w.add_message(ch, 1, b"{}", 1)
        w.finish()
    for opener in (lambda: open_ledger(path), lambda: MCAPStore.open(path), lambda: MCAPStore.open(path, "a")):
        with pytest.raises(NotALedger) as info:
            opener()
        assert "\n" not in str(info.value) and "not a forestboard ledger" in str(info.value)


def test_a_missing_file_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.mcap"
    for opener in (lambda: open_ledger(path), lambda: MCAPStore.open(path, "a")):
        with pytest.raises(LedgerFileMissing) as info:
            opener()
        assert str(path) in str(info.value)
    assert not path.exists()


def test_create_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    MCAPStore.create(path).close()
    with pytest.raises(LedgerError):
        MCAPStore.create(path)


def _compressed_ledger(path: Path) -> tuple[list[Envelope], list[Snapshot]]:
    """Batches big enough to be zstd chunks, with snapshots stored as a key and deltas against it."""
    sealed: list[Envelope] = []
    snaps: list[Snapshot] = []
    with MCAPStore.create(path) as s:
        for i in range(5):
            sealed += s.append(events(len(sealed), 12), s.head().hash)
            h = s.head()
            state = msgspec.json.encode({"grid": list(range(300)), "i": i})
            snaps.append(Snapshot(version=h.count, head_hash=h.hash, state_digest=f"d{i}", state=msgspec.Raw(state)))
            s.put_snapshot(snaps[-1])
    return sealed, snaps


def test_every_cut_of_a_compressed_ledger_with_snapshot_deltas_recovers_a_prefix(tmp_path: Path) -> None:
    path = tmp_path / "z.mcap"
    sealed, snaps = _compressed_ledger(path)
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    seen = set()
    for cut in range(0, len(data), 5):
        result = _recover(cut_path, data[:cut])
        if result is None:
            continue
        got, rec = result
        _assert_valid_prefix(got, sealed)
        assert rec.reason is not None  # type: ignore[attr-defined]
        with open_ledger(cut_path)[0] as s:
            snap = s.snapshot_at_or_before(len(got))
            assert snap is None or snap in snaps
        seen.add(len(got))
    assert seen == {0, 12, 24, 36, 48, 60}


def test_bit_flips_in_a_compressed_ledger_never_return_a_corrupt_event_or_snapshot(tmp_path: Path) -> None:
    path = tmp_path / "z.mcap"
    sealed, snaps = _compressed_ledger(path)
    data = path.read_bytes()
    flip_path = tmp_path / "flip.mcap"
    for offset in range(0, len(data), 9):
        flipped = bytearray(data)
        flipped[offset] ^= 1 << (offset % 8)
        result = _recover(flip_path, bytes(flipped))
        if result is None:
            continue
        got, _ = result
        _assert_valid_prefix(got, sealed)
        with open_ledger(flip_path)[0] as s:
            found = [s.snapshot_at_or_before(v) for v in range(len(got) + 1)]
        assert all(x is None or x in snaps for x in found)
        _assert_fast_path_never_vouches_for_corruption(flip_path, sealed)
