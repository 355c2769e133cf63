"""What every ledger file written with chunks must look like to another MCAP tool (shared by the layout tests)."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Chunk, ChunkIndex, DataEnd, Message, MessageIndex, Metadata
from mcap.stream_reader import StreamReader, breakup_chunk

from ledger.mcap.chunks import COMPRESS_MIN


def check_chunked_layout(path: Path) -> list[Message]:
    """Assert the chunked layout and that mcap's readers agree on it; the messages in file order."""
    with open(path, "rb") as f:
        positioned = []
        pos = 8
        for rec in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            positioned.append((pos, rec))
            pos = f.tell()
    data_end = next(i for i, (_, r) in enumerate(positioned) if isinstance(r, DataEnd))
    chunks: dict[int, Chunk] = {}
    messages: list[Message] = []
    for i, (pos, rec) in enumerate(positioned[:data_end]):
        assert not isinstance(rec, Message), "every message is inside a chunk"
        if isinstance(rec, Chunk):
            inner = breakup_chunk(rec, validate_crc=True)
            assert len(inner) == 1 and isinstance(inner[0], Message), "one message per chunk"
            msg = inner[0]
            assert rec.message_start_time == rec.message_end_time == msg.log_time
            assert rec.compression == ("zstd" if rec.uncompressed_size >= COMPRESS_MIN else "") or (
                rec.compression == "" and msg.channel_id == 3)  # seals are never compressed
            nxt = positioned[i + 1][1]
            assert isinstance(nxt, MessageIndex) and nxt.channel_id == msg.channel_id
            assert [(t, o) for t, o in nxt.records] == [(msg.log_time, 0)]
            chunks[pos] = rec
            messages.append(msg)
    assert isinstance(positioned[data_end - 1][1], Metadata)  # the ledger index, right before DataEnd
    summary_indexes = [r for _, r in positioned[data_end:] if isinstance(r, ChunkIndex)]
    assert [c.chunk_start_offset for c in summary_indexes] == list(chunks)
    for ci in summary_indexes:
        assert ci.compression == chunks[ci.chunk_start_offset].compression
        (offset,) = ci.message_index_offsets.values()
        assert offset == ci.chunk_start_offset + ci.chunk_length
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.chunk_count == len(chunks) == len(summary.chunk_indexes)
        indexed = [m for _, _, m in reader.iter_messages(log_time_order=False)]
    assert [(m.channel_id, m.sequence, m.data) for m in indexed] == [
        (m.channel_id, m.sequence, m.data) for m in messages]
    return messages
