"""The ledger as a chunked, indexed MCAP file, readable by the ``mcap`` CLI and Foxglove, recoverable after a crash.

Layout. The preamble is the Header (profile ``forestboard``), two jsonschema Schemas (the ledger channel's, handed in
by the writer at ``create`` and describing its event kinds, else a generic one; the snapshot channel's), the ledger
and snapshot Channels (JSON) and a ``forestboard.ledger`` Metadata record that marks the file as ours and holds the
sha256 of the batch schema (a Schema record has no CRC). Each append call is one Message on ``/forestboard/ledger``
holding ``{"events":[...]}`` (its ``sequence`` the batch's first seq mod 2**32, its log and publish time the first
event's log_time), framed as its own Chunk record (``chunks``: zstd when big enough, with the CRC of its records)
followed by its MessageIndex, and flushed (``fsync=True`` adds an fsync). Decision: one chunk per append, not
mcap.Writer's buffered MiB chunks, because a buffered chunk holds accepted events in memory that a crash loses; a
crash still loses at most the chunk being written. Measured (XL seed 42): event batches compress 6.6x (27.1 ->
4.1 MB), and a chunk costs ~160 bytes of framing and index, which a one-event append pays in full. Snapshots are
chunks on ``/forestboard/snapshot`` (keys) or ``/forestboard/snapshot_delta`` (zstd deltas against a key,
``snapshot_delta``: 58.9 MB of XL snapshots -> 4.0 MB); seals (``put_seal``) uncompressed chunks on
``/forestboard/seal`` (``seal_channel``). The seal and delta channels' Schema and Channel records come right
before each one's first message, so a file without seals or deltas has neither.
``close()`` writes a ``forestboard.ledger_index`` Metadata record (seq blocks and snapshots -> byte offsets, head),
DataEnd and the summary (a ChunkIndex per chunk, so mcap's seeking readers find every message); its Metadata
index points at our index. Records are written directly rather than through ``Writer``: the Writer costs ~3 us a
message, cannot resume a file, and puts Channel records inside chunks. Files written before chunks (plain Message
records) open and read as they are, and an append reopen keeps their framing.

Reading: with an intact footer, ``open`` reads only the summary offsets, channels and our index (``_read_indexed``);
``read`` seeks to the nearest indexed block and streams the ledger channel's messages from there in file order
(opening chunks, seeking over snapshot chunks and other records), checking seq order and hash linkage as it goes;
recomputing each hash is ``verify_chain``'s job, which the replay layer runs. Without a trusted summary (a crash),
the file is scanned in full (``mcap_scan``): every chunk's CRC and every batch's chain is checked, and the store
holds the longest valid prefix of whole batches; ``recovery`` says where damage starts; a snapshot that does not
open is skipped as a lost cache. ``open_ledger`` always does the full verifying scan. Mode ``"a"`` scans, cuts the
file back to its verified prefix (damaged bytes are kept beside it as ``<name>.damaged-<offset>``) and appends.
"""
from __future__ import annotations

import bisect
import io
import os
import struct
import zlib
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, BinaryIO, Literal, Self

import msgspec
from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader

from .chain import Recovery, seal_batch
from .chunks import Chunker, channel_messages, chunk_index_records, first_message, message_record, messages_until
from .codec import BATCH_SCHEMA, LedgerBatch, decode_batch, decode_snapshot, encode_snapshot
from .envelope import GENESIS_HASH, Envelope, Head, PendingEvent, Snapshot
from .errors import ChainBroken, CorruptLedger, HeadMismatch, LedgerError
from .files import fsync_dir, keep_damaged, ledger_size, locked
from .index import Index, Stats
from .mcap_scan import CHANNELS, FOOTER_LEN, INDEX_NAME, LEDGER_CH, LEDGER_TOPIC, LIBRARY, MAGIC, MARK_NAME, PROFILE
from .mcap_scan import SNAPSHOT_TOPIC as SNAPSHOT_TOPIC  # re-exported
from .mcap_scan import DELTA_CHANNEL, LAZY, SEAL_CHANNEL, Scan, mark_for, schema_records
from .scan import SEQ_MASK as _SEQ_MASK
from .seal_channel import SEAL_TOPIC, SealRecord, as_seals, decode_seal, encode_seal, keys_of, seal_record
from .snapshot_delta import DeltaWriter, decode_delta, expand
from .store import check_range, check_snapshot

if TYPE_CHECKING:
    from .trust import Seal

Mode = Literal["r", "a"]


class _FileWriter:
    """Writes the ledger layout record by record; one flush per call (module docstring).

    Owning the state (index, statistics, chunk entries) lets a file be resumed in place after a scan, which
    mcap's Writer cannot do, and writing records directly saves the Writer's per-message overhead.
    """

    def __init__(self, f: BinaryIO, fsync: bool, resume: Scan | None = None,
                 batch_schema: bytes = BATCH_SCHEMA) -> None:
        self.f, self.fsync, self.chunker = f, fsync, Chunker()
        self.ledger_ch, self.snap_ch = CHANNELS[0].id, CHANNELS[1].id
        self.deltas = DeltaWriter(None if resume is None else resume.last_key)
        # the seal and delta channels' records go right before each one's first message
        self.lazy = [] if resume is None else [c for c in (resume.seal_ch, resume.delta_ch) if c is not None]
        if resume is None:
            self.index, self.stats, self.chunks, self.chunked = Index(), Stats(), [], True
            self.schemas = schema_records(batch_schema)
            rb = RecordBuilder()
            for record in (Header(profile=PROFILE, library=LIBRARY), *self.schemas, *CHANNELS):
                record.write(rb)
            preamble = rb.end()
            mark = _record_bytes(Metadata(name=MARK_NAME, metadata=mark_for(batch_schema)))
            self.mark_index = MetadataIndex(offset=len(MAGIC) + len(preamble), length=len(mark), name=MARK_NAME)
            f.write(MAGIC + preamble + mark)
            self.pos = self.index.data_end = len(MAGIC) + len(preamble) + len(mark)
        else:
            assert resume.mark_index is not None
            self.index, self.stats, self.mark_index = resume.index, resume.stats, resume.mark_index
            self.chunks, self.chunked = resume.chunks, not resume.plain
            self.schemas = schema_records(resume.batch_schema)
            self.pos = self.index.data_end
        self._sync()

    def batch(self, first: int, n: int, head: str, log_time: int, data: bytes) -> None:
        offset = self.pos
        self._message(LEDGER_CH, first & _SEQ_MASK, log_time, data)
        self.index.add_batch(first, n, offset, head, log_time, self.pos)

    def snapshot(self, snapshot: Snapshot, data: bytes) -> None:
        """A key snapshot, or (chunked files) a delta against the last key (``snapshot_delta``)."""
        delta = self.deltas.delta(snapshot, data) if self.chunked else None
        if delta is not None:
            self._register(DELTA_CHANNEL.id)
        offset, v = self.pos, snapshot.version
        if delta is None:
            self._message(self.snap_ch, v & _SEQ_MASK, self.index.last_log_time, data)
            self.deltas.keyed(offset, data)
        else:
            self._message(DELTA_CHANNEL.id, v & _SEQ_MASK, self.index.last_log_time, delta)
        self.index.add_snapshot(v, offset, snapshot.state_digest, self.pos)

    def seal(self, seq: int, data: bytes) -> None:
        """A seal message, never compressed."""
        self._register(SEAL_CHANNEL.id)
        self._message(SEAL_CHANNEL.id, seq & _SEQ_MASK, self.index.last_log_time, data, compress=False)
        self.index.data_end = self.pos

    def _register(self, channel: int) -> None:
        if channel not in self.lazy:
            self.lazy.append(channel)
            head = b"".join(_record_bytes(r) for r in LAZY[channel])
            self.f.write(head)
            self.pos += len(head)

    def _message(self, channel: int, sequence: int, log_time: int, data: bytes, compress: bool = True) -> None:
        if self.chunked:
            blob, entry = self.chunker.frame(self.pos, channel, sequence, log_time, data, compress)
            self.chunks.append(entry)
        else:
            blob = message_record(channel, sequence, log_time, data)
        self.f.write(blob)
        self._sync()
        self.pos += len(blob)
        self.stats.add(channel, log_time)

    def finish(self) -> None:
        """Write the index record, DataEnd, the summary (as mcap.Writer.finish lays it out) and the footer."""
        index = _record_bytes(Metadata(name=INDEX_NAME, metadata={"index": self.index.encode()}))
        metadata_indexes = [self.mark_index, MetadataIndex(offset=self.pos, length=len(index), name=INDEX_NAME)]
        data_end = _record_bytes(DataEnd(data_section_crc=0))
        summary_start = self.pos + len(index) + len(data_end)
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[McapRecord], packed: bytes = b"") -> None:
            start = rb.count
            for record in records:
                record.write(rb)
            rb.write(packed)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=rb.count - start))

        lazy = [LAZY[c] for c in sorted(self.lazy)]
        schemas, channels = (*self.schemas, *(s for s, _ in lazy)), (*CHANNELS, *(c for _, c in lazy))
        group(Opcode.SCHEMA, schemas)
        group(Opcode.CHANNEL, channels)
        st = self.stats
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(channels), channel_message_counts=dict(st.per_channel),
            chunk_count=len(self.chunks), message_count=st.messages, message_end_time=st.end_time,
            message_start_time=st.start_time, metadata_count=len(metadata_indexes), schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, [], chunk_index_records(self.chunks))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for offset in offsets:
            offset.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        footer = _record_bytes(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                      summary_crc=crc))
        self.f.write(index + data_end + summary + footer + MAGIC)
        self._sync()
        self.f.close()

    def _sync(self) -> None:
        self.f.flush()
        if self.fsync:
            os.fsync(self.f.fileno())


def _record_bytes(record: McapRecord) -> bytes:
    rb = RecordBuilder()
    record.write(rb)
    return bytes(rb.end())


def _read_indexed(path: str, size: int) -> tuple[Index, int, int | None] | None:
    """Index, ledger and seal channel ids from an intact summary, or None if the file has none we trust.

    Only the summary offsets, the Channel group and the Metadata index are read: the chunk index group grows
    with the file, so the summary CRC (checked by every verifying scan) is not, and the chain check is what
    vouches for events read this way."""
    if size < 8 + FOOTER_LEN + 8:
        return None
    try:
        with open(path, "rb") as f:
            f.seek(size - 8 - FOOTER_LEN)
            tail = f.read(FOOTER_LEN + 8)
            if tail[-8:] != MAGIC or tail[0] != 0x02 or tail[1:9] != struct.pack("<Q", 20):
                return None
            summary_start, offsets_start = struct.unpack("<QQ", tail[9:25])
            if not 8 < summary_start <= offsets_start < size - 8 - FOOTER_LEN:
                return None
            groups = {rec.group_opcode: rec for rec in _records(f, offsets_start, size - 8 - FOOTER_LEN)
                      if isinstance(rec, SummaryOffset) and summary_start <= rec.group_start
                      and rec.group_start + rec.group_length <= offsets_start}
            entries: dict[str, MetadataIndex] = {}
            channels: dict[str, int] = {}
            for g in (groups[Opcode.CHANNEL], groups[Opcode.METADATA_INDEX]):
                for rec in _records(f, g.group_start, g.group_start + g.group_length):
                    if isinstance(rec, MetadataIndex):
                        entries[rec.name] = rec
                    elif isinstance(rec, Channel):
                        channels[rec.topic] = rec.id
            ledger_ch = channels.get(LEDGER_TOPIC)
            where = entries.get(INDEX_NAME)
            if where is None or MARK_NAME not in entries or ledger_ch is None:
                return None
            rec = next(iter(_records(f, where.offset, where.offset + where.length)))
            if not isinstance(rec, Metadata) or rec.name != INDEX_NAME:
                return None
            return Index.decode(rec.metadata["index"], where.offset), ledger_ch, channels.get(SEAL_TOPIC)
    except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError, msgspec.DecodeError,
            StopIteration, MemoryError, OSError):
        return None


def _records(f: BinaryIO, start: int, end: int) -> list[McapRecord]:
    """The whole records in bytes ``start``..``end`` of ``f`` (a group of the summary, one record)."""
    f.seek(start)
    blob = f.read(end - start)
    out: list[McapRecord] = []
    try:
        out.extend(StreamReader(io.BytesIO(blob), skip_magic=True, record_size_limit=len(blob)).records)
    except EndOfFile:
        pass
    return out


class MCAPStore:
    """A LedgerStore backed by one MCAP file (see the module docstring for layout and recovery)."""

    def __init__(self, path: str, index: Index, channels: tuple[int, int | None], recovery: Recovery,
                 writer: _FileWriter | None = None, seals: list[SealRecord] | None = None) -> None:
        self.path = path
        self.recovery = recovery
        self._index = writer.index if writer is not None else index
        self._ledger_ch, self._seal_ch = channels
        self._seals = seals  # None: not read yet (a file opened through its index reads them on demand)
        self._writer = writer
        self._closed = False

    @classmethod
    def create(cls, path: str | os.PathLike[str], fsync: bool = False, batch_schema: bytes = BATCH_SCHEMA
               ) -> MCAPStore:
        """A new, empty ledger file at ``path``; refuses to overwrite an existing file. ``batch_schema`` is the
        ledger channel's JSON schema (the writer's own, describing its event kinds; a generic one by default)."""
        p = os.fspath(path)
        try:
            f = locked(open(p, "xb"), p)
        except FileExistsError:
            raise LedgerError(f"{p}: file exists; open it instead of creating it") from None
        w = _FileWriter(f, fsync, batch_schema=batch_schema)
        if fsync:
            fsync_dir(p)
        return cls(p, w.index, (w.ledger_ch, None), Recovery(0), w, [])

    @classmethod
    def open(cls, path: str | os.PathLike[str], mode: Mode = "r", fsync: bool = False) -> MCAPStore:
        """Open a ledger: "r" through its summary index when intact; else a full scan. "a" recovers and appends.

        In mode "r" a damaged file raises CorruptLedger (use ``open_ledger`` to read its valid prefix).
        """
        store = _guarded(cls._open, os.fspath(path), mode, fsync, False)
        if mode == "r" and store.recovery.first_bad_seq is not None:
            store.close()
            raise CorruptLedger(store.path, store.recovery)
        return store

    @classmethod
    def _open(cls, p: str, mode: Mode, fsync: bool, full_scan: bool) -> MCAPStore:
        if mode not in ("r", "a"):
            raise LedgerError(f"mode must be 'r' or 'a', not {mode!r}")
        size = ledger_size(p)
        if mode == "r" and not full_scan:
            found = _read_indexed(p, size)
            if found is not None:
                index, ch, seal_ch = found
                return cls(p, index, (ch, seal_ch), Recovery(index.count, index_used=True))
        if mode == "r":
            scan = Scan(p).run()
            assert scan.ledger_ch is not None
            return cls(p, scan.index, (scan.ledger_ch, scan.seal_ch), scan.recovery, seals=scan.seals)
        f = locked(open(p, "r+b"), p)
        try:
            scan = Scan(p).run()
            writer = _resume(scan, f, fsync)
        except BaseException:
            f.close()
            raise
        assert scan.ledger_ch is not None
        return cls(p, scan.index, (scan.ledger_ch, scan.seal_ch), scan.recovery, writer, scan.seals)

    def head(self) -> Head:
        """Count of events and the hash of the last one."""
        return Head(self._index.count, self._index.head)

    def append(self, events: Sequence[PendingEvent], expected_head: str) -> LedgerBatch:
        """Seal ``events`` and write them as one flushed MCAP message if the head is ``expected_head``."""
        w = self._writer if not self._closed and self._writer is not None else self._writable()
        idx = self._index
        if expected_head != idx.head:
            raise HeadMismatch(expected_head, idx.head)
        sealed = seal_batch(events, idx.count, idx.head)
        if sealed:
            w.batch(idx.count, len(sealed), sealed[-1].hash, sealed[0].log_time, sealed.frame)
        return sealed

    def read(self, start: int = 0, stop: int | None = None) -> Iterator[Envelope]:
        """Envelopes with ``start <= seq < stop``, streamed in file order from the nearest indexed block."""
        end = check_range(start, stop, self._index.count)
        if start >= end:
            return iter(())
        return self._stream(start, end)

    def _stream(self, start: int, end: int) -> Iterator[Envelope]:
        idx = self._index
        i = bisect.bisect_right(idx.block_seqs, start) - 1
        expected, offset = idx.block_seqs[i], idx.block_offsets[i]
        prev: str | None = None
        with open(self.path, "rb") as f:
            f.seek(offset)
            frames = channel_messages(f, self._ledger_ch, idx.data_end, frozenset(idx.snap_offsets))
            while True:
                try:
                    envs = decode_batch(next(frames))
                except (ValueError, UnicodeDecodeError, msgspec.DecodeError, StopIteration) as e:
                    raise LedgerError(f"{self.path}: ledger unreadable near seq {expected} ({e})") from None
                for env in envs:
                    if env.seq != expected:
                        raise ChainBroken(expected, str(expected), str(env.seq))
                    if prev is not None and env.prev_hash != prev:
                        raise ChainBroken(env.seq, prev, env.prev_hash)
                    if env.seq >= end:
                        return
                    if env.seq >= start:
                        yield env
                    prev = env.hash
                    expected += 1
                if expected >= end:
                    return

    def put_snapshot(self, snapshot: Snapshot) -> None:
        """Write ``snapshot`` as one flushed message on the snapshot channel."""
        w = self._writable()
        v = snapshot.version
        head = self.head()
        if v == head.count:
            at: str | None = head.hash
        elif 0 < v < head.count:
            at = next(self._stream(v - 1, v)).hash
        else:
            at = GENESIS_HASH if v == 0 else None
        check_snapshot(snapshot, head, at)
        w.snapshot(snapshot, encode_snapshot(snapshot))

    def snapshot_at_or_before(self, version: int) -> Snapshot | None:
        """The newest readable snapshot at or before ``version``; unreadable ones are skipped and reported."""
        idx = self._index
        i = bisect.bisect_right(idx.snap_versions, version)
        while i > 0:
            i -= 1
            snap = self._read_snapshot(idx.snap_offsets[i])
            if snap is not None and snap.version == idx.snap_versions[i]:
                return snap
            note = f"snapshot at byte {idx.snap_offsets[i]} (version {idx.snap_versions[i]}) unreadable"
            if note not in self.recovery.snapshots_ignored:
                self.recovery.snapshots_ignored.append(note)
        return None

    def _read_snapshot(self, offset: int) -> Snapshot | None:
        try:
            with open(self.path, "rb") as f:
                channel, _, data = first_message(f, offset, self._index.data_end)
                if channel == DELTA_CHANNEL.id:
                    data = expand(decode_delta(data), lambda at: self._key_message(f, at))
                elif channel == self._ledger_ch:
                    return None
            return decode_snapshot(data)
        except (ValueError, UnicodeDecodeError, msgspec.DecodeError, OSError):
            return None

    def _key_message(self, f: BinaryIO, offset: int) -> bytes:
        channel, _, data = first_message(f, offset, self._index.data_end)
        if channel != CHANNELS[1].id:  # the snapshot channel
            raise ValueError(f"no key snapshot at byte {offset}")
        return data

    def snapshots(self) -> list[tuple[int, str]]:
        """(version, state_digest) of every indexed snapshot."""
        return list(zip(self._index.snap_versions, self._index.snap_digests))

    def put_seal(self, seal: Seal, key: str) -> None:
        """Write `seal` (made by public key `key`) as one flushed message on the seal channel."""
        w = self._writable()
        rec = seal_record(seal, key, self._index.count)
        w.seal(rec.seq, encode_seal(rec))
        assert self._seals is not None
        self._seals.append(rec)

    def seals(self) -> list[tuple[Seal, str]]:
        """(seal, key) of every seal in file order (a file without the seal channel has none)."""
        return as_seals(self._seal_records())

    def seal_keys(self) -> dict[str, int]:
        """How many seals each public key made."""
        return keys_of(self._seal_records())

    def _seal_records(self) -> list[SealRecord]:
        if self._seals is None:
            self._seals = self._read_seals()
        return self._seals

    def _read_seals(self) -> list[SealRecord]:
        idx, out = self._index, []
        if self._seal_ch is None or not idx.block_offsets:
            return out
        with open(self.path, "rb") as f:
            f.seek(idx.block_offsets[0])  # the first batch: every seal follows it
            try:
                for sequence, data in messages_until(f, self._seal_ch, idx.data_end):
                    out.append(decode_seal(data, sequence, idx.count))
            except ValueError as e:
                raise LedgerError(f"{self.path}: seal unreadable ({e})") from None
        return out

    def close(self) -> None:
        """Write the index and MCAP summary (when writing) and close the file."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None:
            self._writer.finish()

    def _writable(self) -> _FileWriter:
        if self._closed:
            raise LedgerError(f"{self.path}: ledger store is closed")
        if self._writer is None:
            raise LedgerError(f"{self.path}: ledger opened read-only")
        return self._writer

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _resume(scan: Scan, f: BinaryIO, fsync: bool) -> _FileWriter:
    """Cut the file back to its verified prefix (keeping damaged bytes beside it) and continue writing there."""
    end = scan.index.data_end
    if scan.recovery.first_bad_seq is not None:
        scan.recovery.reason = f"{scan.recovery.reason}; damaged bytes kept in {keep_damaged(scan.path, end)}"
    f.truncate(end)
    f.seek(end)
    return _FileWriter(f, fsync, resume=scan)


def open_ledger(path: str | os.PathLike[str], mode: Mode = "r", fsync: bool = False) -> tuple[MCAPStore, Recovery]:
    """Open a ledger file after a full verifying scan; a damaged file yields its valid prefix and the report."""
    store = _guarded(MCAPStore._open, os.fspath(path), mode, fsync, True)
    return store, store.recovery


def _guarded(opener: Callable[[str, Mode, bool, bool], MCAPStore], p: str, mode: Mode, fsync: bool,
             full_scan: bool) -> MCAPStore:
    try:
        return opener(p, mode, fsync, full_scan)
    except OSError as e:
        raise LedgerError(f"{p}: cannot open ledger ({e.strerror or e})") from None
