"""The verifying scan of a ledger file, and the layout constants the writer and the scan share.

The scan walks the records itself, each read whole by its length field (``chunks.walk``): chunks and message
indexes are parsed and checked here (a chunk's CRC, one message at the chunk's own time, its index right after it),
other records by mcap's record classes; each ledger, snapshot, delta or seal message goes to ``ScanTally``. What it
accepts is the layout ``mcap_store`` writes (see its docstring). After DataEnd the summary is checked by the footer
and its CRC, not parsed (its chunk index group grows with the file). This is the second module allowed to import ``mcap``: the writer/reader and the scan are the two
halves of the one MCAP edge, split only to keep each module readable.
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
import zlib
from typing import Self

import msgspec
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Header, Message, Metadata, MetadataIndex, Schema
from mcap.stream_reader import StreamReader

from .chunks import OP_CHUNK, OP_MESSAGE_INDEX, ChunkEntry, FrameError, RawChunk, decompressor, index_channel
from .chunks import inner_messages, open_chunk, parse_chunk, walk
from .codec import BATCH_SCHEMA, SNAPSHOT_SCHEMA
from .errors import CorruptLedger, NotALedger
from .files import ledger_size
from .index import Index
from .scan import ScanTally
from .seal_channel import SEAL_SCHEMA, SEAL_SCHEMA_NAME, SEAL_TOPIC
from .snapshot_delta import DELTA_SCHEMA, DELTA_SCHEMA_NAME, DELTA_TOPIC

LEDGER_TOPIC = "/forestboard/ledger"
SNAPSHOT_TOPIC = "/forestboard/snapshot"
BATCH_SCHEMA_NAME = "forestboard.LedgerBatch"
SNAPSHOT_SCHEMA_NAME = "forestboard.LedgerSnapshot"
PROFILE = "forestboard"
MARK_NAME = "forestboard.ledger"
INDEX_NAME = "forestboard.ledger_index"
MARK = {"format": "forestboard.ledger", "format_version": "1", "ledger_topic": LEDGER_TOPIC,
        "snapshot_topic": SNAPSHOT_TOPIC, "hash": "sha256(prev_hash || canonical body)"}
MAGIC = b"\x89MCAP0\r\n"
FOOTER_LEN = 9 + 20
MESSAGE_OVERHEAD = 9 + 22
LIBRARY = "forestboard.ledger/2"
SCHEMA_DIGEST_KEY = "batch_schema_sha256"
SNAPSHOT_SCHEMA_RECORD = Schema(id=2, name=SNAPSHOT_SCHEMA_NAME, encoding="jsonschema", data=SNAPSHOT_SCHEMA)
CHANNELS = (
    Channel(id=1, topic=LEDGER_TOPIC, message_encoding="json", metadata={}, schema_id=1),
    Channel(id=2, topic=SNAPSHOT_TOPIC, message_encoding="json", metadata={}, schema_id=2),
)
LEDGER_CH = CHANNELS[0].id
SEAL_SCHEMA_RECORD = Schema(id=3, name=SEAL_SCHEMA_NAME, encoding="jsonschema", data=SEAL_SCHEMA)
SEAL_CHANNEL = Channel(id=3, topic=SEAL_TOPIC, message_encoding="json", metadata={}, schema_id=3)
DELTA_SCHEMA_RECORD = Schema(id=4, name=DELTA_SCHEMA_NAME, encoding="jsonschema", data=DELTA_SCHEMA)
DELTA_CHANNEL = Channel(id=4, topic=DELTA_TOPIC, message_encoding="json", metadata={}, schema_id=4)
LAZY = {SEAL_CHANNEL.id: (SEAL_SCHEMA_RECORD, SEAL_CHANNEL), DELTA_CHANNEL.id: (DELTA_SCHEMA_RECORD, DELTA_CHANNEL)}


def schema_records(batch_schema: bytes) -> tuple[Schema, Schema]:
    return Schema(id=1, name=BATCH_SCHEMA_NAME, encoding="jsonschema", data=batch_schema), SNAPSHOT_SCHEMA_RECORD


def mark_for(batch_schema: bytes) -> dict[str, str]:
    """The mark of a new file: MARK and the digest of its batch schema (a schema record has no CRC)."""
    return {**MARK, SCHEMA_DIGEST_KEY: hashlib.sha256(batch_schema).hexdigest()}


def _parse(opcode: int, content: bytes) -> object:
    """A record other than a chunk or message index, parsed by mcap's record classes."""
    blob = struct.pack("<BQ", opcode, len(content)) + content
    return next(iter(StreamReader(io.BytesIO(blob), skip_magic=True, record_size_limit=len(blob)).records), None)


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
            expected = {BATCH_SCHEMA_NAME: self.batch_schema, SNAPSHOT_SCHEMA_NAME: SNAPSHOT_SCHEMA,
                        SEAL_SCHEMA_NAME: SEAL_SCHEMA, DELTA_SCHEMA_NAME: DELTA_SCHEMA}.get(rec.name)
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
            self.index.data_end = max(self.index.data_end, end)  # written just before the channel's first message
        return True

    def _take_metadata(self, rec: Metadata, start: int, end: int) -> bool:
        if rec.name == MARK_NAME:
            digest = rec.metadata.get(SCHEMA_DIGEST_KEY)
            schema_ok = (hashlib.sha256(self.batch_schema).hexdigest() == digest if digest is not None
                         else self.batch_schema == BATCH_SCHEMA)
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
            self._index_ok = (written.count, written.head) == (v.count, v.head) and start == self.index.data_end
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
        """A chunk holds exactly one message, whose times it repeats, and passes its CRC; a snapshot chunk that
        does not (its MessageIndex names the channel) is a cache lost, anything else is damage."""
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
