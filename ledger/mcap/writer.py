"""Writing a ledger file record by record, in the layout of ``layout``, one flush per call.

Records are written directly rather than through mcap's ``Writer``: the Writer costs ~3 us a message, cannot
resume a file, and puts Channel records inside chunks. Owning the state (index, statistics, chunk entries)
lets a file be resumed in place after a verifying scan: ``resume`` cuts the file back to its verified prefix
(damaged bytes are kept beside it as ``<name>.damaged-<offset>``) and continues writing there.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Sequence
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Statistics,
    SummaryOffset,
)

from ..codec import BATCH_SCHEMA
from ..envelope import Snapshot
from ..files import keep_damaged
from .chunks import ChunkEntry, Chunker, chunk_index_records, message_record
from .index import Index, Stats
from .layout import (
    CHANNELS,
    DELTA_CHANNEL,
    INDEX_NAME,
    LAZY,
    LEDGER_CH,
    LIBRARY,
    MAGIC,
    MARK_NAME,
    PROFILE,
    SEAL_CHANNEL,
    SEQ_MASK,
    SNAPSHOT_CH,
    mark_for,
    schema_records,
)
from .scan import Scan
from .snapshots import DeltaWriter


class FileWriter:
    """Writes the ledger layout record by record; one flush per call (module docstring)."""

    def __init__(self, f: BinaryIO, fsync: bool, resume: Scan | None = None,
                 batch_schema: bytes = BATCH_SCHEMA) -> None:
        self.f, self.fsync, self.chunker = f, fsync, Chunker()
        self.deltas = DeltaWriter(None if resume is None else resume.last_key)
        # the seal and delta channels' records go right before each one's first message
        self.lazy = [] if resume is None else [c for c in (resume.seal_ch, resume.delta_ch) if c is not None]
        self.chunks: list[ChunkEntry]
        if resume is None:
            self.index, self.stats, self.chunks, self.chunked = Index(), Stats(), [], True
            self.schemas = schema_records(batch_schema)
            rb = RecordBuilder()
            for record in (Header(profile=PROFILE, library=LIBRARY), *self.schemas, *CHANNELS):
                record.write(rb)
            preamble = rb.end()
            mark = record_bytes(Metadata(name=MARK_NAME, metadata=mark_for(batch_schema)))
            mark_at = len(MAGIC) + len(preamble)
            self.mark_index = MetadataIndex(offset=mark_at, length=len(mark), name=MARK_NAME)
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
        """The ledger-channel message of a batch of ``n`` events from seq ``first``."""
        offset = self.pos
        self._message(LEDGER_CH, first & SEQ_MASK, log_time, data)
        self.index.add_batch(first, n, offset, head, log_time, self.pos)

    def snapshot(self, snapshot: Snapshot, data: bytes) -> None:
        """A key snapshot, or (chunked files) a delta against the last key (``snapshots``)."""
        delta = self.deltas.delta(snapshot, data) if self.chunked else None
        if delta is not None:
            self._register(DELTA_CHANNEL.id)
        offset, v = self.pos, snapshot.version
        if delta is None:
            self._message(SNAPSHOT_CH, v & SEQ_MASK, self.index.last_log_time, data)
            self.deltas.keyed(offset, data)
        else:
            self._message(DELTA_CHANNEL.id, v & SEQ_MASK, self.index.last_log_time, delta)
        self.index.add_snapshot(v, offset, snapshot.state_digest, self.pos)

    def seal(self, seq: int, data: bytes) -> None:
        """A seal message, never compressed."""
        self._register(SEAL_CHANNEL.id)
        self._message(SEAL_CHANNEL.id, seq & SEQ_MASK, self.index.last_log_time, data, compress=False)
        self.index.data_end = self.pos

    def _register(self, channel: int) -> None:
        if channel not in self.lazy:
            self.lazy.append(channel)
            head = b"".join(record_bytes(r) for r in LAZY[channel])
            self.f.write(head)
            self.pos += len(head)

    def _message(self, channel: int, sequence: int, log_time: int, data: bytes,
                 compress: bool = True) -> None:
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
        index = record_bytes(Metadata(name=INDEX_NAME, metadata={"index": self.index.encode()}))
        index_entry = MetadataIndex(offset=self.pos, length=len(index), name=INDEX_NAME)
        metadata_indexes = [self.mark_index, index_entry]
        data_end = record_bytes(DataEnd(data_section_crc=0))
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
            message_start_time=st.start_time, metadata_count=len(metadata_indexes),
            schema_count=len(schemas))])
        group(Opcode.CHUNK_INDEX, [], chunk_index_records(self.chunks))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for offset in offsets:
            offset.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        footer = record_bytes(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                     summary_crc=crc))
        self.f.write(index + data_end + summary + footer + MAGIC)
        self._sync()
        self.f.close()

    def _sync(self) -> None:
        self.f.flush()
        if self.fsync:
            os.fsync(self.f.fileno())


def record_bytes(record: McapRecord) -> bytes:
    """The bytes of one record as mcap's record classes lay it out."""
    rb = RecordBuilder()
    record.write(rb)
    return bytes(rb.end())


def resume(scan: Scan, f: BinaryIO, fsync: bool) -> FileWriter:
    """Cut the file back to its verified prefix (damaged bytes kept beside it) and continue writing there."""
    end = scan.index.data_end
    if scan.recovery.first_bad_seq is not None:
        scan.recovery.reason = f"{scan.recovery.reason}; damaged bytes kept in {keep_damaged(scan.path, end)}"
    f.truncate(end)
    f.seek(end)
    return FileWriter(f, fsync, resume=scan)
