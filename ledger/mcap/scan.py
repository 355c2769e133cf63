"""The verifying scan of a ledger file: every record checked, the longest valid prefix kept, damage located.

The scan walks the records itself, each read whole by its length field (``chunks.walk``): chunks and message
indexes are parsed and checked here (a chunk's CRC, one message at the chunk's own time, its index right after
it), other records by mcap's record classes. What it accepts is the layout the writer lays down (``layout``).
After DataEnd the summary is checked by the footer and its CRC, not parsed (its chunk index group grows with
the file).

What each ledger, snapshot, delta or seal message means is ``ScanTally``'s part, whatever framing carried it.
A batch must decode, fit its message header and extend the chain; a snapshot that does not fit the chain is
ignored (a cache); a seal must decode and seal an event already read. The first record that fails marks where
damage starts (``Recovery``): nothing from it on is kept, and a reopen for append cuts the file there.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from typing import Self

import msgspec
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Header, Message, Metadata, MetadataIndex, Schema
from mcap.stream_reader import StreamReader

from ..chain import ChainVerifier
from ..envelope import Recovery
from ..codec import BATCH_SCHEMA, LedgerBatch, decode_batch, decode_snapshot
from ..errors import CorruptLedger, NotALedger
from ..files import ledger_size
from .chunks import (
    MESSAGE_OVERHEAD,
    OP_CHUNK,
    OP_MESSAGE_INDEX,
    ChunkEntry,
    FrameError,
    RawChunk,
    decompressor,
    index_channel,
    inner_messages,
    open_chunk,
    parse_chunk,
    walk,
)
from .index import Index, Stats
from .layout import (
    BATCH_SCHEMA_NAME,
    CHANNELS,
    DELTA_CHANNEL,
    FOOTER_LEN,
    INDEX_NAME,
    KNOWN_SCHEMAS,
    LEDGER_TOPIC,
    MAGIC,
    MARK,
    MARK_NAME,
    PROFILE,
    SCHEMA_DIGEST_KEY,
    SEAL_CHANNEL,
    SEQ_MASK,
    SNAPSHOT_TOPIC,
    schema_matches_mark,
)
from .seals import SEAL_TOPIC, SealRecord, decode_seal
from .snapshots import decode_delta


class ScanTally:
    """The chain, index, statistics, seals and recovery report a verifying pass builds, message by message."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.index = Index()
        self.recovery = Recovery(0)
        self.stats = Stats()
        self.seals: list[SealRecord] = []
        self.key_offsets: set[int] = set()  # snapshots a delta may be based on
        # offset, message, deltas since: a writer resumes it
        self.last_key: tuple[int, bytes, int] | None = None
        self._verifier = ChainVerifier()
        self._data_ended = False

    def _damage(self, offset: int, reason: str, bad_seq: bool = True) -> None:
        if self.recovery.reason is None:
            self.recovery.damage_offset = offset
            self.recovery.reason = reason
            self.recovery.first_bad_seq = self._verifier.count if bad_seq else None

    def _torn(self, start: int, size: int, detail: str) -> None:
        if self._data_ended:
            self._damage(self.index.data_end, f"summary section damaged ({detail})", bad_seq=False)
        elif start >= size:
            self._damage(start, "ledger was not closed (file ends after a whole record); "
                         "recovered by a full scan", bad_seq=False)
        else:
            self._damage(start, f"torn or unreadable record at byte {start} ({detail})")

    def _take_batch(self, rec: Message, start: int, end: int) -> bool:
        v = self._verifier
        first, head = v.count, v.head
        try:
            envs = decode_batch(rec.data)
        except (msgspec.DecodeError, msgspec.ValidationError) as e:
            self._damage(start, f"batch at byte {start} does not decode ({e})")
            return False
        reason = _frame_problem(rec, envs, first)
        if reason is None:
            reason = v.extend(envs)
            if reason is not None:
                reason = f"seq {v.count}: {reason}"
        if reason is not None:
            v.reset(first, head)
            self._damage(start, f"batch at byte {start} fails the chain check ({reason})")
            return False
        self.index.add_batch(first, len(envs), start, v.head, envs[0].log_time, end)
        self.stats.add(rec.channel_id, rec.log_time)
        return True

    def _take_seal(self, rec: Message, start: int, end: int) -> bool:
        try:
            self.seals.append(decode_seal(rec.data, rec.sequence, self._verifier.count))
        except ValueError as e:
            self._damage(start, f"seal at byte {start} {e}")
            return False
        self.stats.add(rec.channel_id, rec.log_time)
        self.index.data_end = end
        return True

    def _take_snapshot(self, rec: Message, start: int, end: int) -> None:
        self.stats.add(rec.channel_id, rec.log_time)
        try:
            snap = decode_snapshot(rec.data)
            self._fits(rec, snap.version, snap.head_hash)
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as e:
            self.recovery.snapshots_ignored.append(f"snapshot at byte {start}: {e}")
            self.index.data_end = end
            return
        self.key_offsets.add(start)
        self.last_key = (start, bytes(rec.data), 0)
        self.index.add_snapshot(snap.version, start, snap.state_digest, end)

    def _take_delta(self, rec: Message, start: int, end: int) -> None:
        """A snapshot stored as a delta: its fields must fit the chain and its key be a snapshot already read
        (the delta itself is expanded, and checked by its frame checksum, when it is read)."""
        self.stats.add(rec.channel_id, rec.log_time)
        try:
            delta = decode_delta(rec.data)
            self._fits(rec, delta.version, delta.head_hash)
            if delta.base not in self.key_offsets:
                raise ValueError(f"its key (byte {delta.base}) is no snapshot read before it")
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as e:
            self.recovery.snapshots_ignored.append(f"snapshot delta at byte {start}: {e}")
            self.index.data_end = end
            return
        if self.last_key is not None and self.last_key[0] == delta.base:
            self.last_key = (delta.base, self.last_key[1], self.last_key[2] + 1)
        self.index.add_snapshot(delta.version, start, delta.state_digest, end)

    def _fits(self, rec: Message, version: int, head_hash: str) -> None:
        if version > self._verifier.count or rec.sequence != version & SEQ_MASK:
            raise ValueError(f"version {version} does not fit the ledger at this point")
        if version == self._verifier.count and head_hash != self._verifier.head:
            raise ValueError(f"head_hash does not match the chain at version {version}")


def _frame_problem(rec: Message, envs: LedgerBatch, first: int) -> str | None:
    if not envs:
        return "empty batch"
    if (rec.sequence != first & SEQ_MASK or rec.log_time != envs[0].log_time
            or rec.publish_time != rec.log_time):
        return "message header disagrees with its events"
    return None


def _parse(opcode: int, content: bytes) -> object:
    """A record other than a chunk or message index, parsed by mcap's record classes."""
    blob = struct.pack("<BQ", opcode, len(content)) + content
    reader = StreamReader(io.BytesIO(blob), skip_magic=True, record_size_limit=len(blob))
    return next(iter(reader.records), None)


class Scan(ScanTally):
    """A full verifying pass over a ledger file (what each message means: ``ScanTally``)."""

    def __init__(self, path: str) -> None:
        super().__init__(path)
        self.mark_index: MetadataIndex | None = None
        self.ledger_ch: int | None = None
        self.snap_ch: int | None = None
        self.seal_ch: int | None = None
        self.delta_ch: int | None = None
        self.chunks: list[ChunkEntry] = []
        self.plain = False  # an unchunked message was read: a resumed writer keeps that framing
        self.batch_schema = BATCH_SCHEMA
        self._chunk_end = -1
        self._unzstd = decompressor()
        self._marked = False
        self._index_ok = False

    def run(self) -> Self:
        """Walk the whole file once; afterwards the index, seals and recovery report hold what it found."""
        size = ledger_size(self.path)
        with open(self.path, "rb") as f:
            lead = f.read(8)
            if lead != MAGIC[: len(lead)]:
                raise NotALedger(self.path, "not an MCAP file (bad magic)")
            if len(lead) < 8:
                self._damage(len(lead), "file ends inside the MCAP magic")
                raise CorruptLedger(self.path, self.recovery)
            records, start = walk(f, 8, size), 8
            while True:
                try:
                    opcode, start, content = next(records)
                    end = start + 9 + len(content)
                    if opcode == OP_CHUNK:
                        ok = self._take_chunk(parse_chunk(content), start, end, f)
                    elif opcode == OP_MESSAGE_INDEX:
                        ok = self._take_index(content, start, end)
                    else:
                        ok = self._take(_parse(opcode, content), start, end)
                except StopIteration:
                    break
                except (FrameError, McapError, struct.error, ValueError, UnicodeDecodeError, MemoryError,
                        OverflowError) as e:
                    if isinstance(e, FrameError) and str(e).startswith("chunk"):
                        self._damage(start, f"chunk at byte {start} unreadable ({e})")
                    else:
                        self._torn(start, size, f"{type(e).__name__}: {e}")
                    break
                if not ok:
                    break
                if self._data_ended:
                    self._check_summary(f, size, end)  # by its CRC, without parsing every chunk index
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

    def _take(self, rec: object, start: int, end: int) -> bool:
        if isinstance(rec, Header):
            if rec.profile != PROFILE:
                raise NotALedger(self.path, f"an MCAP file with profile {rec.profile!r}, not {PROFILE!r}")
        elif isinstance(rec, Schema):
            if rec.name == BATCH_SCHEMA_NAME and rec.encoding == "jsonschema":
                self.batch_schema = rec.data  # checked against the mark's digest
            expected = self.batch_schema if rec.name == BATCH_SCHEMA_NAME else KNOWN_SCHEMAS.get(rec.name)
            if expected is not None and (rec.data != expected or rec.encoding != "jsonschema"):
                self._damage(start, f"schema {rec.name} damaged")
                return False
        elif isinstance(rec, Channel):
            return self._take_channel(rec, start, end)
        elif isinstance(rec, Metadata):
            return self._take_metadata(rec, start, end)
        elif isinstance(rec, Message):
            self.plain = True
            return self._take_message(rec, start, end, end - start == MESSAGE_OVERHEAD + len(rec.data))
        elif isinstance(rec, DataEnd):
            self._data_ended = True
        return True

    def _take_channel(self, rec: Channel, start: int, end: int) -> bool:
        expected = {c.topic: c for c in (*CHANNELS, SEAL_CHANNEL, DELTA_CHANNEL)}.get(rec.topic)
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
            if rec.topic == SEAL_TOPIC:
                self.seal_ch = rec.id
            else:
                self.delta_ch = rec.id
            # written just before the channel's first message
            self.index.data_end = max(self.index.data_end, end)
        return True

    def _take_metadata(self, rec: Metadata, start: int, end: int) -> bool:
        if rec.name == MARK_NAME:
            digest = rec.metadata.get(SCHEMA_DIGEST_KEY)
            schema_ok = schema_matches_mark(self.batch_schema, digest)
            marked = {k: v for k, v in rec.metadata.items() if k != SCHEMA_DIGEST_KEY}
            if marked != MARK or self.ledger_ch is None or self.snap_ch is None or not schema_ok:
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
            chain_ok = (written.count, written.head) == (v.count, v.head)
            self._index_ok = chain_ok and start == self.index.data_end
        return True

    def _take_index(self, content: bytes, start: int, end: int) -> bool:
        """A MessageIndex must follow its chunk and index its one message."""
        last = self.chunks[-1] if self.chunks and start == self._chunk_end else None
        if last is None or content != struct.pack("<HIQQ", last.channel, 16, last.start_time, 0):
            self._damage(start, f"message index at byte {start} does not follow its chunk")
            return False
        self.chunks[-1] = last._replace(index_offset=start, index_length=end - start)
        self.index.data_end = end
        return True

    def _take_chunk(self, rec: RawChunk, start: int, end: int, f: io.BufferedReader) -> bool:
        """A chunk holds exactly one message, whose times it repeats, and passes its CRC; a snapshot chunk
        that does not (its MessageIndex names the channel) is a cache lost, anything else is damage."""
        try:
            records = open_chunk(rec.compression, rec.body, rec.size, rec.crc, True, self._unzstd)
            (msg, *more) = [Message(channel_id=c, sequence=q, log_time=t, publish_time=p, data=d)
                            for c, q, t, p, d in inner_messages(records)]
            if more or not rec.start_time == rec.end_time == msg.log_time:
                raise FrameError("chunk does not hold exactly one message at its own time")
        except (FrameError, ValueError) as e:
            here = f.tell()
            lost_snapshot = index_channel(f, end) in {self.snap_ch, self.delta_ch} - {None}
            f.seek(here)
            if not lost_snapshot or not self._marked:
                self._damage(start, f"chunk at byte {start} unreadable ({e})")
                return False
            assert self.snap_ch is not None  # a mark is accepted only after both channels
            self.recovery.snapshots_ignored.append(f"snapshot at byte {start}: {e}")
            channel, self.index.data_end = self.snap_ch, end
        else:
            if not self._take_message(msg, start, end, True):
                return False
            channel = msg.channel_id
        self.chunks.append(ChunkEntry(rec.start_time, rec.end_time, start, end - start, channel, 0, 0,
                                      rec.compression, len(rec.body), rec.size))
        self._chunk_end = end
        return True

    def _take_message(self, rec: Message, start: int, end: int, framed: bool) -> bool:
        if not self._marked:
            self._damage(start, "message before the forestboard.ledger mark")
            return False
        if not framed:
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
        if rec.channel_id == self.delta_ch:
            self._take_delta(rec, start, end)
            return True
        self._damage(start, f"message on unknown channel {rec.channel_id}")
        return False

    def _check_summary(self, f: io.BufferedReader, size: int, data_end: int) -> None:
        """The footer at the end of the file must point at the summary after DataEnd, whose CRC must hold."""
        footer = size - 8 - FOOTER_LEN
        tail = os.pread(f.fileno(), FOOTER_LEN + 8, footer) if footer >= data_end else b""
        if len(tail) < FOOTER_LEN + 8 or tail[-8:] != MAGIC or tail[:9] != struct.pack("<BQ", 0x02, 20):
            self._damage(self.index.data_end, "summary section damaged (no footer at the end)", bad_seq=False)
            self._index_ok = False
            return
        summary_start, _, crc = struct.unpack("<QQI", tail[9:29])
        if not data_end <= summary_start < footer:
            self._damage(self.index.data_end, "footer does not point at the summary", bad_seq=False)
            self._index_ok = False
            return
        blob = os.pread(f.fileno(), footer + 9 + 16 - summary_start, summary_start)
        if crc and zlib.crc32(blob) != crc:
            self._damage(self.index.data_end, "summary section fails its CRC", bad_seq=False)
            self._index_ok = False
