"""Reading a ledger file through its index: events from the nearest block, snapshots and seals by offset.

With an intact footer, ``read_indexed`` reads only the summary offsets, the channels and our index; ``stream``
seeks to the nearest indexed block and streams the ledger channel's messages from there in file order (opening
chunks, seeking over snapshot chunks and other records), checking seq order and hash linkage as it goes;
recomputing each hash is ``verify_chain``'s job, which the replay layer runs. A file without a trusted summary
(a crash) is not read here but by the verifying scan (``scan``). A snapshot that does not open is a lost cache
(None), never damage to the chain.
"""

from __future__ import annotations

import bisect
import io
import struct
from collections.abc import Iterator
from typing import BinaryIO

import msgspec
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, McapRecord, Metadata, MetadataIndex, SummaryOffset
from mcap.stream_reader import StreamReader

from ..codec import decode_batch, decode_snapshot
from ..envelope import Envelope, Snapshot
from ..errors import ChainBroken, LedgerError
from .chunks import channel_messages, first_message, messages_until
from .index import Index
from .layout import DELTA_CHANNEL, FOOTER_LEN, INDEX_NAME, LEDGER_TOPIC, MAGIC, MARK_NAME, SNAPSHOT_CH
from .seals import SEAL_TOPIC, SealRecord, decode_seal
from .snapshots import decode_delta, expand


def read_indexed(path: str, size: int) -> tuple[Index, int, int | None] | None:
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


def stream(path: str, idx: Index, ledger_ch: int, start: int, end: int) -> Iterator[Envelope]:
    """Envelopes with ``start <= seq < end <= idx.count``, streamed from the nearest indexed block on."""
    i = bisect.bisect_right(idx.block_seqs, start) - 1
    expected, offset = idx.block_seqs[i], idx.block_offsets[i]
    prev: str | None = None
    with open(path, "rb") as f:
        f.seek(offset)
        frames = channel_messages(f, ledger_ch, idx.data_end, frozenset(idx.snap_offsets))
        while True:
            try:
                envs = decode_batch(next(frames))
            except (ValueError, UnicodeDecodeError, msgspec.DecodeError, StopIteration) as e:
                raise LedgerError(f"{path}: ledger unreadable near seq {expected} ({e})") from None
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


def read_snapshot(path: str, idx: Index, ledger_ch: int, offset: int) -> Snapshot | None:
    """The snapshot (a key, or a delta expanded against its key) at byte ``offset``; None if it won't open."""
    try:
        with open(path, "rb") as f:
            channel, _, data = first_message(f, offset, idx.data_end)
            if channel == DELTA_CHANNEL.id:
                data = expand(decode_delta(data), lambda at: _key_message(f, at, idx.data_end))
            elif channel == ledger_ch:
                return None
        return decode_snapshot(data)
    except (ValueError, UnicodeDecodeError, msgspec.DecodeError, OSError):
        return None


def _key_message(f: BinaryIO, offset: int, limit: int) -> bytes:
    channel, _, data = first_message(f, offset, limit)
    if channel != SNAPSHOT_CH:
        raise ValueError(f"no key snapshot at byte {offset}")
    return data


def read_seals(path: str, idx: Index, seal_ch: int | None) -> list[SealRecord]:
    """Every seal on channel ``seal_ch`` in file order (none without it); LedgerError if one is unreadable."""
    out: list[SealRecord] = []
    if seal_ch is None or not idx.block_offsets:
        return out
    with open(path, "rb") as f:
        f.seek(idx.block_offsets[0])  # the first batch: every seal follows it
        try:
            for sequence, data in messages_until(f, seal_ch, idx.data_end):
                out.append(decode_seal(data, sequence, idx.count))
        except ValueError as e:
            raise LedgerError(f"{path}: seal unreadable ({e})") from None
    return out
