"""What any MCAP file holds, channel by channel (`forestboard info`, like `mcap info` / `ros2 bag info`).

A file with a summary section is answered from it (its statistics give the message count per channel and the
time span); a file without one (a ledger torn by a crash, a recording still being written) is walked record by
record until its end or its first unreadable record, so it is answered for what can be read, and says so
(`complete` False). Nothing here checks a ledger's chain: that is the verifying scan's job (scan.py); this only
lists what the file says it holds, for a ledger and for any other MCAP (a Foxglove export) alike."""

from __future__ import annotations

import os
import struct
from collections import Counter

import msgspec
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ..errors import NotALedger

MAGIC = b"\x89MCAP0\r\n"
# what mcap's readers raise on a damaged file, short or garbled anywhere (the fuzz tests of `info` meet each)
_UNREADABLE = (McapError, ValueError, EOFError, OSError, MemoryError, struct.error, KeyError, IndexError,
               UnicodeDecodeError)


class ChannelSummary(msgspec.Struct, frozen=True, kw_only=True):
    topic: str
    messages: int
    message_encoding: str
    schema: str
    schema_encoding: str


class FileSummary(msgspec.Struct, frozen=True, kw_only=True):
    """The channels of an MCAP file with their message counts, its time span (log time, ns), profile, library
    and metadata record names; `complete` is False when the file has no readable summary section."""

    profile: str
    library: str
    channels: list[ChannelSummary]
    messages: int
    start_ns: int | None
    end_ns: int | None
    metadata: list[str]
    complete: bool


def survey(path: str) -> FileSummary:
    """The channels and counts of the MCAP file at `path`; NotALedger when it is not an MCAP file at all."""
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise NotALedger(path, "not an MCAP file (bad magic)")
        f.seek(0)
        try:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
        except _UNREADABLE:
            summary, header = None, None
        if summary is not None and summary.statistics is not None and header is not None:
            stats = summary.statistics
            counts = dict(stats.channel_message_counts)
            chans = [_channel(c, summary.schemas.get(c.schema_id), counts.get(c.id, 0))
                     for c in sorted(summary.channels.values(), key=lambda c: c.id)]
            names = [m.name for m in summary.metadata_indexes]
            span = (stats.message_start_time, stats.message_end_time) if stats.message_count else (None, None)
            return FileSummary(profile=header.profile, library=header.library, channels=chans,
                               messages=stats.message_count, start_ns=span[0], end_ns=span[1], metadata=names,
                               complete=True)
        f.seek(0)
        return _walk(f, os.fstat(f.fileno()).st_size)


def _channel(c: Channel, s: Schema | None, n: int) -> ChannelSummary:
    return ChannelSummary(topic=c.topic, messages=n, message_encoding=c.message_encoding,
                          schema=s.name if s is not None else "", schema_encoding=s.encoding if s is not None else "")


def _walk(f: object, size: int) -> FileSummary:
    """Every record up to the end or the first unreadable one (a file without its summary section)."""
    header: Header | None = None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: Counter[int] = Counter()
    names: list[str] = []
    start = end = None
    try:
        for rec in StreamReader(f, record_size_limit=size).records:  # type: ignore[arg-type]
            if isinstance(rec, Message):
                counts[rec.channel_id] += 1
                start = rec.log_time if start is None else min(start, rec.log_time)
                end = rec.log_time if end is None else max(end, rec.log_time)
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Header):
                header = rec
            elif isinstance(rec, Metadata):
                names.append(rec.name)
    except _UNREADABLE:
        pass
    chans = [_channel(c, schemas.get(c.schema_id), counts[c.id]) for c in sorted(channels.values(), key=lambda c: c.id)]
    return FileSummary(profile=header.profile if header else "", library=header.library if header else "",
                       channels=chans, messages=sum(counts.values()), start_ns=start, end_ns=end, metadata=names,
                       complete=False)
