"""Seals beside the chain: every store keeps them in order, the MCAP file holds them on their own channel (durable
like a batch, cut like any torn record, invisible to a ledger that was never signed), and other tools still read
the file."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jsonschema
import msgspec
import pytest
from mcap.reader import make_reader

from ledger import (
    GENESIS_HASH,
    SEAL_TOPIC,
    CorruptLedger,
    LedgerError,
    LedgerStore,
    MCAPStore,
    Snapshot,
    open_ledger,
)
from ledger.trust import Seal, Signer
from layout_check import check_chunked_layout
from ledger_samples import events

FIXTURE = Path(__file__).parent / "data" / "pre-seal.mcap"  # written before the seal channel existed
SIGNER = Signer.generate()


def _sealed_batches(store: LedgerStore, sizes: tuple[int, ...] = (3, 1, 4, 2)) -> list[Seal]:
    """Append batches of `sizes` events, sealing each one right after it as the governor does."""
    seals = []
    for n in sizes:
        batch = store.append(events(store.head().count, n), store.head().hash)
        seals.append(SIGNER.sign(batch[-1].seq, batch[-1].hash))
        store.put_seal(seals[-1], SIGNER.public_key)
    return seals


def test_a_store_keeps_seals_in_order_with_their_key(store: LedgerStore) -> None:
    assert store.seals() == []
    seals = _sealed_batches(store)
    assert store.seals() == [(s, SIGNER.public_key) for s in seals]
    assert [s.seq for s, _ in store.seals()] == [2, 3, 7, 9]
    other = Signer.generate()
    store.put_seal(other.sign(9, seals[-1].hash), other.public_key)
    assert store.seal_keys() == dict(sorted({SIGNER.public_key: 4, other.public_key: 1}.items()))


@pytest.mark.parametrize("bad", ["past-the-head", "negative", "short-hash", "upper-hex", "sig", "key"])
def test_a_store_refuses_a_malformed_seal_or_one_on_no_stored_event(store: LedgerStore, bad: str) -> None:
    store.append(events(0, 2), GENESIS_HASH)
    seal = SIGNER.sign(1, store.head().hash)
    key = SIGNER.public_key
    if bad == "past-the-head":
        seal = SIGNER.sign(2, store.head().hash)
    elif bad == "negative":
        seal = Seal(seq=-1, hash=seal.hash, sig=seal.sig)
    elif bad == "short-hash":
        seal = Seal(seq=1, hash=seal.hash[:10], sig=seal.sig)
    elif bad == "upper-hex":
        seal = Seal(seq=1, hash=seal.hash.upper(), sig=seal.sig)
    elif bad == "sig":
        seal = Seal(seq=1, hash=seal.hash, sig="zz" * 64)
    else:
        key = key[:-2]
    with pytest.raises(LedgerError, match="seal on seq"):
        store.put_seal(seal, key)
    assert store.seals() == []


def test_a_closed_store_refuses_seals(store: LedgerStore) -> None:
    store.append(events(0, 1), GENESIS_HASH)
    store.close()
    with pytest.raises(LedgerError):
        store.put_seal(SIGNER.sign(0, store.head().hash), SIGNER.public_key)


def test_seals_read_back_through_the_index_the_scan_and_an_append_reopen(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        first = _sealed_batches(s)
    want = [(x, SIGNER.public_key) for x in first]
    with MCAPStore.open(path) as s:
        assert s.recovery.index_used and s.seals() == want
    store, rec = open_ledger(path)
    with store:
        assert rec.reason is None and store.seals() == want
    with MCAPStore.open(path, "a") as s:
        assert s.seals() == want
        more = _sealed_batches(s, (2,))
    with MCAPStore.open(path) as s:
        assert s.seals() == want + [(more[0], SIGNER.public_key)]
        assert s.head().count == 12


def test_a_ledger_never_signed_has_no_seal_channel(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        s.append(events(0, 3), GENESIS_HASH)
    assert SEAL_TOPIC.encode() not in path.read_bytes()
    with MCAPStore.open(path) as s:
        assert s.seals() == []


def test_a_ledger_written_before_seals_existed_opens_and_can_be_sealed_after_a_reopen(tmp_path: Path) -> None:
    with MCAPStore.open(FIXTURE) as s:
        assert s.recovery.index_used and s.head().count == 7 and s.seals() == []
        old = list(s.read())
    store, rec = open_ledger(FIXTURE)
    with store:
        assert rec.reason is None and store.seals() == [] and list(store.read()) == old
    path = tmp_path / "old.mcap"
    shutil.copyfile(FIXTURE, path)
    with MCAPStore.open(path, "a") as s:
        seal = SIGNER.sign(6, s.head().hash)
        s.put_seal(seal, SIGNER.public_key)
    for opened in (MCAPStore.open(path), open_ledger(path)[0]):
        with opened as s:
            assert list(s.read()) == old and s.seals() == [(seal, SIGNER.public_key)]


def test_an_unclosed_ledger_keeps_every_flushed_seal(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    s = MCAPStore.create(path)
    seals = _sealed_batches(s)
    store, rec = open_ledger(path)  # the writer is still open: what a crash right now would leave
    with store:
        assert rec.first_bad_seq is None and "not closed" in (rec.reason or "")
        assert store.seals() == [(x, SIGNER.public_key) for x in seals]
    s.close()


def test_a_ledger_torn_inside_its_trailing_seal_recovers_every_event(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        seals = _sealed_batches(s)
    data = path.read_bytes()
    last_sig = data.rindex(seals[-1].sig.encode())
    path.write_bytes(data[:last_sig + 10])
    with pytest.raises(CorruptLedger):
        MCAPStore.open(path)
    store, rec = open_ledger(path)
    with store:
        assert store.head().count == 10 and rec.first_bad_seq == 10 and "torn" in (rec.reason or "")
        assert [x for x, _ in store.seals()] == seals[:-1]
    with MCAPStore.open(path, "a") as s:  # recovery cuts the torn seal; sealing again continues the file
        assert s.head().count == 10
        s.put_seal(seals[-1], SIGNER.public_key)
    with MCAPStore.open(path) as s:
        assert s.recovery.index_used and [x for x, _ in s.seals()] == seals
    assert len(list(tmp_path.glob("l.mcap.damaged-*"))) == 1


def test_every_cut_of_a_sealed_ledger_recovers_a_prefix_of_its_events_and_seals(tmp_path: Path) -> None:
    src = tmp_path / "l.mcap"
    with MCAPStore.create(src) as s:
        seals = _sealed_batches(s, (2, 1, 3))
        every = list(s.read())
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    start = data.index(b'{"events":[{')  # from the first batch on (a cut before it leaves no ledger)
    for n in range(start, len(data), 7):
        cut.write_bytes(data[:n])
        store, _ = open_ledger(cut)
        with store:
            got, kept = list(store.read()), [x for x, _ in store.seals()]
        assert got == every[: len(got)]
        assert kept == seals[: len(kept)] and all(x.seq < len(got) for x in kept)


def test_a_seal_that_does_not_decode_is_damage_not_a_seal(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        seals = _sealed_batches(s, (2, 2))
    data = path.read_bytes()
    at = data.rindex(b'{"seq":3')
    path.write_bytes(data[:at] + b'{"seq":"3' + data[at + 8:])
    store, rec = open_ledger(path)
    with store:
        assert rec.reason is not None and "byte" in rec.reason
        assert "does not decode" in rec.reason or "CRC" in rec.reason  # the chunk's CRC sees it first
        assert store.head().count == 4 and [x for x, _ in store.seals()] == seals[:1]


def test_the_summary_counts_the_seal_channel_and_other_tools_validate_it(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        s.append(events(0, 2), GENESIS_HASH)
        h = s.head()
        s.put_snapshot(Snapshot(version=2, head_hash=h.hash, state_digest="d", state=msgspec.Raw(b"{}")))
        seals = _sealed_batches(s, (1, 2))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        by_topic = {c.topic: c.id for c in summary.channels.values()}
        assert set(by_topic) == {"/forestboard/ledger", "/forestboard/snapshot", SEAL_TOPIC}
        counts = summary.statistics.channel_message_counts
        assert counts[by_topic[SEAL_TOPIC]] == 2 and counts[by_topic["/forestboard/ledger"]] == 3
        assert summary.statistics.channel_count == 3 and summary.statistics.schema_count == 3
        docs = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            doc = json.loads(message.data)
            jsonschema.validate(doc, json.loads(schema.data))
            if channel.topic == SEAL_TOPIC:
                assert message.sequence == doc["seq"]
                docs.append(doc)
    assert docs == [{"seq": x.seq, "hash": x.hash, "sig": x.sig, "key": SIGNER.public_key} for x in seals]


def test_a_sealed_file_keeps_the_chunked_layout_across_a_reopen(tmp_path: Path) -> None:
    path = tmp_path / "l.mcap"
    with MCAPStore.create(path) as s:
        _sealed_batches(s)
    with MCAPStore.open(path, "a") as s:
        _sealed_batches(s, (1,))
    messages = check_chunked_layout(path)
    assert [m.channel_id for m in messages] == [1, 3] * 5
