"""The ledger as an MCAP file, readable by the ``mcap`` CLI and Foxglove, recoverable after a crash.

Layout (byte for byte what ``mcap.Writer(use_chunking=False)`` writes for the same calls; a test holds them
equal): no chunks, because a chunked writer keeps up to a MiB of accepted events in memory that a crash loses.
The preamble is the Header (profile ``forestboard``), two jsonschema Schemas, the ledger and snapshot Channels
(JSON) and a ``forestboard.ledger`` Metadata record that marks the file as ours. Each append call is one Message
on ``/forestboard/ledger`` holding ``{"events":[...]}``; its ``sequence`` is the batch's first seq (mod 2**32,
MCAP's field is 32 bits), its log and publish time the first event's log_time; the file is flushed after every
append (``fsync=True`` adds an fsync). Snapshots are Messages on ``/forestboard/snapshot``. Seals (``put_seal``, the
governor's signature after a batch) are flushed Messages on ``/forestboard/seal`` (``seal_channel``); that channel's
Schema and Channel records come right before the first seal, so an unsigned ledger has the layout above and files
written before seals existed open as they are (``seals()`` is empty). ``close()`` writes a
``forestboard.ledger_index`` Metadata record (seq blocks and snapshots -> byte offsets, head), DataEnd and the
summary, whose Metadata index points at it. Messages are written as records directly rather than through
``Writer.add_message``: the Writer costs ~3 us a message (the single-append target leaves ~6 us for everything)
and cannot resume a file, which reopening a ledger for append needs.

Reading: with an intact summary (its CRC checked), ``open`` reads only the footer, the summary and the index;
``read`` seeks to the nearest indexed block and streams the ledger channel's messages from there in file order
(by opcode and length, seeking over snapshots), checking seq order and hash linkage as it goes; recomputing each
hash is ``verify_chain``'s job, which the replay layer runs (doing it in both places would halve replay speed). Without a trusted summary (a crash), the
file is scanned in full through ``StreamReader`` (the seeking reader returns nothing for a torn file), every batch
is chain-verified, and the store holds the longest valid prefix of whole batches; ``recovery`` says where damage
starts. An unchunked record has no CRC, so the chain is the check: a batch that fails it, and everything after,
is never returned; a seal that does not decode or seals no event before it is damage too (``scan``).
``open_ledger`` always does the full verifying scan. Mode ``"a"`` scans, cuts the file back to its verified
prefix (damaged bytes are kept beside it as ``<name>.damaged-<offset>``) and appends in place.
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
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader

from .chain import Recovery, seal_batch
from .codec import BATCH_SCHEMA, SNAPSHOT_SCHEMA, LedgerBatch, decode_batch, decode_snapshot, encode_snapshot
from .envelope import GENESIS_HASH, Envelope, Head, PendingEvent, Snapshot
from .errors import ChainBroken, CorruptLedger, HeadMismatch, LedgerError, NotALedger
from .files import fsync_dir, keep_damaged, ledger_size, locked
from .index import Index, Stats
from .scan import SEQ_MASK as _SEQ_MASK
from .scan import ScanTally
from .seal_channel import SEAL_SCHEMA, SEAL_SCHEMA_NAME, SEAL_TOPIC, SealRecord, as_seals, decode_seal, encode_seal
from .seal_channel import keys_of, seal_record
from .store import check_range, check_snapshot

if TYPE_CHECKING:
    from .trust import Seal

LEDGER_TOPIC = "/forestboard/ledger"
SNAPSHOT_TOPIC = "/forestboard/snapshot"
BATCH_SCHEMA_NAME = "forestboard.LedgerBatch"
SNAPSHOT_SCHEMA_NAME = "forestboard.LedgerSnapshot"
PROFILE = "forestboard"
MARK_NAME = "forestboard.ledger"
INDEX_NAME = "forestboard.ledger_index"
MARK = {"format": "forestboard.ledger", "format_version": "1", "ledger_topic": LEDGER_TOPIC,
        "snapshot_topic": SNAPSHOT_TOPIC, "hash": "sha256(prev_hash || canonical body)"}
_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 9 + 20
_MESSAGE_OVERHEAD = 9 + 22
_pack_message_head = struct.Struct("<BQHIQQ").pack
_OP_MESSAGE = int(Opcode.MESSAGE)
_unpack_record_head = struct.Struct("<BQH").unpack
LIBRARY = "forestboard.ledger/1"
_SCHEMAS = (
    Schema(id=1, name=BATCH_SCHEMA_NAME, encoding="jsonschema", data=BATCH_SCHEMA),
    Schema(id=2, name=SNAPSHOT_SCHEMA_NAME, encoding="jsonschema", data=SNAPSHOT_SCHEMA),
)
_CHANNELS = (
    Channel(id=1, topic=LEDGER_TOPIC, message_encoding="json", metadata={}, schema_id=1),
    Channel(id=2, topic=SNAPSHOT_TOPIC, message_encoding="json", metadata={}, schema_id=2),
)
_LEDGER_CH = _CHANNELS[0].id
_SEAL_SCHEMA = Schema(id=3, name=SEAL_SCHEMA_NAME, encoding="jsonschema", data=SEAL_SCHEMA)
_SEAL_CHANNEL = Channel(id=3, topic=SEAL_TOPIC, message_encoding="json", metadata={}, schema_id=3)

Mode = Literal["r", "a"]


class _FileWriter:
    """Writes the ledger layout record by record with mcap's record classes; one flush per call.

    The bytes are exactly those of ``mcap.Writer(use_chunking=False)`` given the same calls (a test checks it);
    writing Message records directly saves the Writer's per-message overhead, and owning the state lets a file
    be resumed in place after a scan, which the Writer cannot do.
    """

    def __init__(self, f: BinaryIO, fsync: bool, resume: _Scan | None = None) -> None:
        self.f = f
        self.fsync = fsync
        self.ledger_ch, self.snap_ch = _CHANNELS[0].id, _CHANNELS[1].id
        self.sealed = resume is not None and resume.seal_ch is not None  # the seal channel is in the file
        if resume is None:
            self.index = Index()
            self.stats = Stats()
            rb = RecordBuilder()
            for record in (Header(profile=PROFILE, library=LIBRARY), *_SCHEMAS, *_CHANNELS):
                record.write(rb)
            preamble = rb.end()
            mark = _record_bytes(Metadata(name=MARK_NAME, metadata=MARK))
            self.mark_index = MetadataIndex(offset=len(_MAGIC) + len(preamble), length=len(mark), name=MARK_NAME)
            f.write(_MAGIC + preamble + mark)
            self.pos = self.index.data_end = len(_MAGIC) + len(preamble) + len(mark)
        else:
            assert resume.mark_index is not None
            self.index, self.stats, self.mark_index = resume.index, resume.stats, resume.mark_index
            self.pos = self.index.data_end
        self._sync()

    def batch(self, first: int, n: int, head: str, log_time: int, data: bytes) -> None:
        offset, f, size = self.pos, self.f, len(data)
        f.write(_pack_message_head(_OP_MESSAGE, 22 + size, _LEDGER_CH, first & _SEQ_MASK, log_time, log_time))
        f.write(data)
        f.flush()
        if self.fsync:
            os.fsync(f.fileno())
        self.pos = end = offset + _MESSAGE_OVERHEAD + size
        st = self.stats
        if log_time < st.start_time or st.messages == 0:
            st.start_time = log_time
        if log_time > st.end_time:
            st.end_time = log_time
        st.per_channel[_LEDGER_CH] = st.per_channel.get(_LEDGER_CH, 0) + 1
        st.messages += 1
        self.index.add_batch(first, n, offset, head, log_time, end)

    def snapshot(self, snapshot: Snapshot, data: bytes) -> None:
        offset = self.pos
        self._message(self.snap_ch, snapshot.version & _SEQ_MASK, self.index.last_log_time, data)
        self.index.add_snapshot(snapshot.version, offset, snapshot.state_digest, self.pos)

    def seal(self, seq: int, data: bytes) -> None:
        """A seal message; the seal channel's Schema and Channel records go right before the file's first."""
        if not self.sealed:
            self.sealed = True
            head = _record_bytes(_SEAL_SCHEMA) + _record_bytes(_SEAL_CHANNEL)
            self.f.write(head)
            self.pos += len(head)
        self._message(_SEAL_CHANNEL.id, seq & _SEQ_MASK, self.index.last_log_time, data)
        self.index.data_end = self.pos

    def _message(self, channel: int, sequence: int, log_time: int, data: bytes) -> None:
        self.f.write(_pack_message_head(_OP_MESSAGE, 22 + len(data), channel, sequence, log_time, log_time))
        self.f.write(data)
        self._sync()
        self.pos += _MESSAGE_OVERHEAD + len(data)
        self.stats.add(channel, log_time)

    def finish(self) -> None:
        """Write the index record, DataEnd, the summary (as mcap.Writer.finish lays it out) and the footer."""
        index = _record_bytes(Metadata(name=INDEX_NAME, metadata={"index": self.index.encode()}))
        metadata_indexes = [self.mark_index, MetadataIndex(offset=self.pos, length=len(index), name=INDEX_NAME)]
        data_end = _record_bytes(DataEnd(data_section_crc=0))
        summary_start = self.pos + len(index) + len(data_end)
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[McapRecord]) -> None:
            start = rb.count
            for record in records:
                record.write(rb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=rb.count - start))

        schemas, channels = ((*_SCHEMAS, _SEAL_SCHEMA), (*_CHANNELS, _SEAL_CHANNEL)) if self.sealed else (
            _SCHEMAS, _CHANNELS)
        group(Opcode.SCHEMA, schemas)
        group(Opcode.CHANNEL, channels)
        st = self.stats
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(channels), channel_message_counts=dict(st.per_channel),
            chunk_count=0, message_count=st.messages, message_end_time=st.end_time,
            message_start_time=st.start_time, metadata_count=len(metadata_indexes), schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, [])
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
        self.f.write(index + data_end + summary + footer + _MAGIC)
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


class _Scan(ScanTally):
    """A full verifying pass over a ledger file through StreamReader (what each record means: ``ScanTally``)."""

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.mark_index: MetadataIndex | None = None
        self.ledger_ch: int | None = None
        self.snap_ch: int | None = None
        self.seal_ch: int | None = None
        self._marked = False
        self._index_ok = False

    def run(self) -> Self:
        size = ledger_size(self.path)
        with open(self.path, "rb") as f:
            lead = f.read(8)
            if lead != _MAGIC[: len(lead)]:
                raise NotALedger(self.path, "not an MCAP file (bad magic)")
            if len(lead) < 8:
                self._damage(len(lead), "file ends inside the MCAP magic")
                raise CorruptLedger(self.path, self.recovery)
            f.seek(0)
            records = StreamReader(f, record_size_limit=size).records
            start = 8
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    break
                except (McapError, struct.error, ValueError, UnicodeDecodeError, MemoryError, OverflowError) as e:
                    self._torn(start, size, f"{type(e).__name__}: {e}")
                    break
                end = f.tell()
                if not self._take(rec, start, end, f):
                    break
                start = end
        self.index.count, self.index.head = self._verifier.count, self._verifier.head
        self.recovery.intact_events = self._verifier.count
        if not self._marked:
            if self.recovery.reason is None or self._data_ended:
                raise NotALedger(self.path, "an MCAP file without the forestboard.ledger mark")
            raise CorruptLedger(self.path, self.recovery)
        if self.recovery.reason is None and not (self._data_ended and self._index_ok):
            self._damage(self.index.data_end, "ledger was not closed (no index); recovered by a full scan",
                         bad_seq=False)
        return self

    def _take(self, rec: object, start: int, end: int, f: io.BufferedReader) -> bool:
        if self._data_ended:
            if isinstance(rec, Footer):
                self._check_summary(rec, start, f)
            return True
        if isinstance(rec, Header):
            if rec.profile != PROFILE:
                raise NotALedger(self.path, f"an MCAP file with profile {rec.profile!r}, not {PROFILE!r}")
        elif isinstance(rec, Schema):
            expected = {BATCH_SCHEMA_NAME: BATCH_SCHEMA, SNAPSHOT_SCHEMA_NAME: SNAPSHOT_SCHEMA,
                        SEAL_SCHEMA_NAME: SEAL_SCHEMA}.get(rec.name)
            if expected is not None and (rec.data != expected or rec.encoding != "jsonschema"):
                self._damage(start, f"schema {rec.name} damaged")
                return False
        elif isinstance(rec, Channel):
            return self._take_channel(rec, start, end)
        elif isinstance(rec, Metadata):
            return self._take_metadata(rec, start, end)
        elif isinstance(rec, Message):
            return self._take_message(rec, start, end)
        elif isinstance(rec, DataEnd):
            self._data_ended = True
        return True

    def _take_channel(self, rec: Channel, start: int, end: int) -> bool:
        expected = {c.topic: c for c in (*_CHANNELS, _SEAL_CHANNEL)}.get(rec.topic)
        if expected is None:
            return True
        if rec != expected:
            self._damage(start, f"channel {rec.topic} damaged")
            return False
        if rec.topic == LEDGER_TOPIC:
            self.ledger_ch = rec.id
        elif rec.topic == SNAPSHOT_TOPIC:
            self.snap_ch = rec.id
        else:
            self.seal_ch = rec.id
            self.index.data_end = max(self.index.data_end, end)  # written just before the first seal
        return True

    def _take_metadata(self, rec: Metadata, start: int, end: int) -> bool:
        if rec.name == MARK_NAME:
            if rec.metadata != MARK or self.ledger_ch is None or self.snap_ch is None:
                self._damage(start, "forestboard.ledger mark or channels damaged")
                return False
            self._marked = True
            self.mark_index = MetadataIndex(offset=start, length=end - start, name=MARK_NAME)
            self.index.data_end = end
        elif rec.name == INDEX_NAME and self._marked:
            try:
                written = Index.decode(rec.metadata.get("index", ""), start)
            except (msgspec.DecodeError, ValueError) as e:
                self._damage(start, f"ledger index unreadable ({e})", bad_seq=False)
                return True
            v = self._verifier
            self._index_ok = (written.count, written.head) == (v.count, v.head) and start == self.index.data_end
        return True

    def _take_message(self, rec: Message, start: int, end: int) -> bool:
        if not self._marked:
            self._damage(start, "message before the forestboard.ledger mark")
            return False
        if end - start != _MESSAGE_OVERHEAD + len(rec.data):
            self._damage(start, f"unexpected bytes before the message at byte {start}")
            return False
        self._index_ok = False
        if rec.channel_id == self.ledger_ch:
            return self._take_batch(rec, start, end)
        if rec.channel_id == self.snap_ch:
            self._take_snapshot(rec, start, end)
            return True
        if rec.channel_id == self.seal_ch:
            return self._take_seal(rec, start, end)
        self._damage(start, f"message on unknown channel {rec.channel_id}")
        return False

    def _check_summary(self, footer: Footer, start: int, f: io.BufferedReader) -> None:
        if not self.index.data_end < footer.summary_start < start:
            self._damage(self.index.data_end, "footer does not point at the summary", bad_seq=False)
            self._index_ok = False
            return
        here = f.tell()
        f.seek(footer.summary_start)
        blob = f.read(start + 9 + 16 - footer.summary_start)
        f.seek(here)
        if footer.summary_crc and zlib.crc32(blob) != footer.summary_crc:
            self._damage(self.index.data_end, "summary section fails its CRC", bad_seq=False)
            self._index_ok = False


def _channel_messages(f: BinaryIO, channel: int, limit: int) -> Iterator[bytes]:
    """The data of each Message record on ``channel`` from the file's position on, in file order.

    Within the summary-checked data section records are read by their opcode and length alone (what
    ``StreamReader`` parses, without building a record object for each): every other record, snapshot messages
    included, is seeked over unread. A record that is cut short or longer than ``limit`` raises McapError."""
    read, seek = f.read, f.seek
    while True:
        head = read(11)
        if len(head) < 11:
            raise McapError(f"record cut short at byte {f.tell() - len(head)}")
        opcode, length, channel_id = _unpack_record_head(head)
        if length > limit:
            raise McapError(f"record length {length} exceeds limit {limit}")
        if opcode != _OP_MESSAGE or channel_id != channel:
            seek(length - 2, 1)
            continue
        content = read(length - 2)
        if len(content) < length - 2 or length < 22:
            raise McapError(f"message record cut short at byte {f.tell() - len(content)}")
        yield content[20:]


def _seal_messages(f: BinaryIO, channel: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(sequence, data) of each Message on ``channel`` from the file's position up to byte ``end``, by opcode
    and length as ``_channel_messages`` reads them."""
    pos = f.tell()
    while pos < end:
        head = f.read(11)
        if len(head) < 11:
            raise McapError(f"record cut short at byte {pos}")
        opcode, length, channel_id = _unpack_record_head(head)
        if pos + 9 + length > end or length < 2:
            raise McapError(f"record at byte {pos} runs past the data")
        if opcode == _OP_MESSAGE and channel_id == channel and length >= 22:
            content = f.read(length - 2)
            yield struct.unpack_from("<I", content)[0], content[20:]
        else:
            f.seek(length - 2, 1)
        pos += 9 + length


def _read_indexed(path: str, size: int) -> tuple[Index, int, int | None] | None:
    """Index, ledger and seal channel ids from an intact summary, or None if the file has none we trust."""
    if size < 8 + _FOOTER_LEN + 8:
        return None
    try:
        with open(path, "rb") as f:
            f.seek(size - 8 - _FOOTER_LEN)
            tail = f.read(_FOOTER_LEN + 8)
            if tail[-8:] != _MAGIC or tail[0] != 0x02 or tail[1:9] != struct.pack("<Q", 20):
                return None
            summary_start, _, crc = struct.unpack("<QQI", tail[9:29])
            if not 8 < summary_start < size - 8 - _FOOTER_LEN:
                return None
            f.seek(summary_start)
            summary = f.read()
            if crc and zlib.crc32(summary[: len(summary) - 12]) != crc:
                return None
            entries: dict[str, MetadataIndex] = {}
            channels: dict[str, int] = {}
            for rec in StreamReader(io.BytesIO(summary), skip_magic=True, record_size_limit=len(summary)).records:
                if isinstance(rec, MetadataIndex):
                    entries[rec.name] = rec
                elif isinstance(rec, Channel):
                    channels[rec.topic] = rec.id
            ledger_ch = channels.get(LEDGER_TOPIC)
            where = entries.get(INDEX_NAME)
            if where is None or MARK_NAME not in entries or ledger_ch is None:
                return None
            f.seek(where.offset)
            blob = f.read(where.length)
            rec = next(iter(StreamReader(io.BytesIO(blob), skip_magic=True).records))
            if not isinstance(rec, Metadata) or rec.name != INDEX_NAME:
                return None
            return Index.decode(rec.metadata["index"], where.offset), ledger_ch, channels.get(SEAL_TOPIC)
    except (McapError, struct.error, ValueError, KeyError, UnicodeDecodeError, msgspec.DecodeError,
            StopIteration, MemoryError, OSError):
        return None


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
    def create(cls, path: str | os.PathLike[str], fsync: bool = False) -> MCAPStore:
        """A new, empty ledger file at ``path``; refuses to overwrite an existing file."""
        p = os.fspath(path)
        try:
            f = locked(open(p, "xb"), p)
        except FileExistsError:
            raise LedgerError(f"{p}: file exists; open it instead of creating it") from None
        w = _FileWriter(f, fsync)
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
            scan = _Scan(p).run()
            assert scan.ledger_ch is not None
            return cls(p, scan.index, (scan.ledger_ch, scan.seal_ch), scan.recovery, seals=scan.seals)
        f = locked(open(p, "r+b"), p)
        try:
            scan = _Scan(p).run()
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
            frames = _channel_messages(f, self._ledger_ch, idx.data_end)
            while True:
                try:
                    envs = decode_batch(next(frames))
                except (McapError, ValueError, UnicodeDecodeError, msgspec.DecodeError, StopIteration) as e:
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
                f.seek(offset)
                rec = next(iter(StreamReader(f, skip_magic=True, record_size_limit=self._index.data_end).records))
            if not isinstance(rec, Message):
                return None
            return decode_snapshot(rec.data)
        except (McapError, struct.error, ValueError, UnicodeDecodeError, msgspec.DecodeError, StopIteration,
                OSError):
            return None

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
                for sequence, data in _seal_messages(f, self._seal_ch, idx.data_end):
                    out.append(decode_seal(data, sequence, idx.count))
            except (McapError, ValueError) as e:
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


def _resume(scan: _Scan, f: BinaryIO, fsync: bool) -> _FileWriter:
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
