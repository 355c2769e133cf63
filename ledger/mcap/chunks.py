"""MCAP Chunk framing of the ledger file, record by record with ``struct`` (the MCAP spec's layouts) and zstd.

Every append is one Chunk record holding exactly one Message record, followed by that chunk's MessageIndex
record, written and flushed together: a crash loses at most the chunk being written, as with unchunked
messages, and every MCAP reader (the ``mcap`` Python reader, the ``mcap`` CLI, Foxglove) decompresses chunks
natively. A chunk whose records are at least ``COMPRESS_MIN`` bytes is zstd-compressed; a smaller one is
stored with compression ``""`` (allowed by the spec): compressing a few hundred bytes saves little and costs
more than the rest of an append. Each chunk carries the CRC of its uncompressed records, which the verifying
scan checks; the indexed read path leaves the check to the hash chain, as it does for unchunked messages.
``ChunkEntry`` is what the summary's ChunkIndex record says about a chunk.

Reading (``channel_messages``, ``messages_until``) walks records by opcode and length from a file position,
takes plain Message records (files written before chunks) and opens Chunk records, seeking over everything
else. Nothing here imports ``mcap``: the writer, the reader and the scan, which do, own the other record
types.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from typing import BinaryIO, NamedTuple

import zstandard

OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
COMPRESS_MIN = 1024
MESSAGE_OVERHEAD = 9 + 22  # opcode, length; channel, sequence, log_time, publish_time
_pack_message_head = struct.Struct("<BQHIQQ").pack
_pack_chunk_head = struct.Struct("<BQQQQI").pack  # opcode, length; start, end, uncompressed size, crc
_unpack_chunk_head = struct.Struct("<QQQII").unpack_from  # start, end, size, crc, compression length
# MessageIndex: opcode, length, channel, array bytes, (time, offset)
_pack_index = struct.Struct("<BQHIQQ").pack
_unpack_head = struct.Struct("<BQ").unpack
_unpack_channel = struct.Struct("<H").unpack_from
_unpack_clen = struct.Struct("<I").unpack_from
_CHUNK_FIXED = 8 + 8 + 8 + 4 + 4  # the chunk's fields before the compression string
_INDEX_LEN = 2 + 4 + 16


class FrameError(ValueError):
    """A record that is cut short, runs past the data or does not open."""


class ChunkEntry(NamedTuple):
    """What the summary's ChunkIndex record says about one chunk (offsets are file offsets)."""

    start_time: int
    end_time: int
    offset: int
    length: int
    channel: int
    index_offset: int
    index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


def chunk_index_records(entries: list[ChunkEntry]) -> bytes:
    """The summary's ChunkIndex records for ``entries`` (the layout mcap's ``ChunkIndex.write`` produces;
    packed here because building a million of them through mcap's RecordBuilder costs seconds)."""
    out = []
    for c in entries:
        kind = c.compression.encode()
        offsets = struct.pack("<IHQ", 10, c.channel, c.index_offset) if c.index_length else b"\0\0\0\0"
        body = b"".join((struct.pack("<QQQQ", c.start_time, c.end_time, c.offset, c.length), offsets,
                         struct.pack("<QI", c.index_length, len(kind)), kind,
                         struct.pack("<QQ", c.compressed_size, c.uncompressed_size)))
        out.append(struct.pack("<BQ", OP_CHUNK_INDEX, len(body)) + body)
    return b"".join(out)


class Chunker:
    """Frames one message as a Chunk record and its MessageIndex; owns the writer's zstd compressor."""

    def __init__(self, level: int = 1) -> None:
        self._zstd = zstandard.ZstdCompressor(level=level)

    def frame(self, offset: int, channel: int, sequence: int, log_time: int, data: bytes,
              compress: bool = True) -> tuple[bytes, ChunkEntry]:
        """The bytes of the Chunk and MessageIndex records for one message, written at file ``offset``."""
        records = _pack_message_head(OP_MESSAGE, 22 + len(data), channel, sequence, log_time, log_time) + data
        size = len(records)
        if compress and size >= COMPRESS_MIN:
            kind, body = b"zstd", self._zstd.compress(records)
        else:
            kind, body = b"", records
        length = _CHUNK_FIXED + len(kind) + 8 + len(body)
        head = _pack_chunk_head(OP_CHUNK, length, log_time, log_time, size, zlib.crc32(records))
        chunk = b"".join((head, struct.pack("<I", len(kind)), kind, struct.pack("<Q", len(body)), body))
        index = _pack_index(OP_MESSAGE_INDEX, _INDEX_LEN, channel, 16, log_time, 0)
        entry = ChunkEntry(log_time, log_time, offset, len(chunk), channel, offset + len(chunk), len(index),
                           kind.decode(), len(body), size)
        return chunk + index, entry


def decompressor() -> zstandard.ZstdDecompressor:
    """A zstd decompressor for one reader to reuse across chunks (not to be shared between threads)."""
    return zstandard.ZstdDecompressor()


def index_channel(f: BinaryIO, offset: int) -> int | None:
    """The channel of the MessageIndex record at ``offset`` (after a chunk), or None if there is none."""
    f.seek(offset)
    head = f.read(11)
    if len(head) < 11 or head[0] != OP_MESSAGE_INDEX:
        return None
    return int(struct.unpack_from("<H", head, 9)[0])


def message_record(channel: int, sequence: int, log_time: int, data: bytes) -> bytes:
    """An unchunked Message record (the framing of files written before chunks)."""
    return _pack_message_head(OP_MESSAGE, 22 + len(data), channel, sequence, log_time, log_time) + data


class RawChunk(NamedTuple):
    """A Chunk record's fields, its body still compressed."""

    start_time: int
    end_time: int
    size: int
    crc: int
    compression: str
    body: bytes


def parse_chunk(content: bytes) -> RawChunk:
    """The fields of a Chunk record's content; FrameError if they do not fill it exactly."""
    try:
        start, end, size, crc, clen = _unpack_chunk_head(content)
        kind = content[_CHUNK_FIXED : _CHUNK_FIXED + clen].decode()
        (blen,) = struct.unpack_from("<Q", content, _CHUNK_FIXED + clen)
    except (struct.error, UnicodeDecodeError) as e:
        raise FrameError(f"chunk header unreadable ({e})") from None
    if _CHUNK_FIXED + clen + 8 + blen != len(content):
        raise FrameError("chunk length disagrees with its record")
    return RawChunk(start, end, size, crc, kind, content[_CHUNK_FIXED + clen + 8 :])


def walk(f: BinaryIO, pos: int, size: int) -> Iterator[tuple[int, int, bytes]]:
    """(opcode, start offset, content) of each record from ``pos`` to the end of the file (``size`` bytes),
    each read whole by its length field; FrameError for a record cut short."""
    f.seek(pos)
    read = f.read
    while True:
        head = read(9)
        if not head:
            return
        if len(head) < 9:
            raise FrameError("file ends inside a record header")
        opcode, length = _unpack_head(head)
        if length > size - pos - 9:
            raise FrameError(f"record length {length} runs past the end of the file")
        content = read(length)
        if len(content) < length:
            raise FrameError("file ends inside a record")
        yield opcode, pos, content
        pos += 9 + length


def chunk_records(content: bytes | memoryview, check_crc: bool,
                  unzstd: zstandard.ZstdDecompressor | None = None) -> tuple[int, int, bytes]:
    """(message_start_time, message_end_time, uncompressed records) of a Chunk record's content (after its
    opcode and length); FrameError if it does not open or, with ``check_crc``, fails its CRC."""
    try:
        start, end, size, crc, clen = _unpack_chunk_head(content)
        kind = bytes(content[_CHUNK_FIXED : _CHUNK_FIXED + clen])
        (blen,) = struct.unpack_from("<Q", content, _CHUNK_FIXED + clen)
        body = content[_CHUNK_FIXED + clen + 8 :]
    except struct.error as e:
        raise FrameError(f"chunk header cut short ({e})") from None
    if blen != len(body):
        raise FrameError("chunk length disagrees with its record")
    return start, end, open_chunk(kind.decode(errors="replace"), body, size, crc, check_crc, unzstd)


def open_chunk(compression: str, body: bytes | memoryview, size: int, crc: int, check_crc: bool,
               unzstd: zstandard.ZstdDecompressor | None = None) -> bytes:
    """A chunk's uncompressed records; FrameError if they do not open or, with ``check_crc``, fail the CRC.
    ``unzstd``: a decompressor to reuse (making one costs ~10 us, more than opening a small chunk)."""
    if compression == "zstd":
        try:
            records = (unzstd or zstandard.ZstdDecompressor()).decompress(body, max_output_size=size)
        except zstandard.ZstdError as e:
            raise FrameError(f"chunk does not decompress ({e})") from None
    elif compression == "":
        records = bytes(body)
    else:
        raise FrameError(f"chunk compression {compression!r} is not one this ledger writes")
    if len(records) != size or (check_crc and zlib.crc32(records) != crc):
        raise FrameError("chunk fails its size or CRC check")
    return records


def inner_messages(records: bytes) -> Iterator[tuple[int, int, int, int, bytes]]:
    """(channel, sequence, log_time, publish_time, data) of each Message record in a chunk's records."""
    pos, n = 0, len(records)
    while pos < n:
        if pos + 9 > n:
            raise FrameError("record inside a chunk cut short")
        opcode, length = struct.unpack_from("<BQ", records, pos)
        if pos + 9 + length > n:
            raise FrameError("record inside a chunk runs past the chunk")
        if opcode == OP_MESSAGE:
            if length < 22:
                raise FrameError("message inside a chunk cut short")
            channel, seq, log_time, publish = struct.unpack_from("<HIQQ", records, pos + 9)
            yield channel, seq, log_time, publish, records[pos + 31 : pos + 9 + length]
        pos += 9 + length


def channel_messages(f: BinaryIO, channel: int, limit: int, skip: frozenset[int] = frozenset()
                     ) -> Iterator[bytes]:
    """The data of each Message on ``channel`` from the file's position on, in file order, plain or chunked.

    Records are read by opcode and length alone; other records, and chunks starting at an offset in ``skip``
    (snapshots), are seeked over unread, and a chunk that does not open is passed over (the caller checks seq
    continuity). A record cut short or longer than ``limit`` raises FrameError."""
    read, seek = f.read, f.seek
    unzstd = decompressor()
    pos = f.tell()
    while True:
        head = read(9)
        if len(head) < 9:
            raise FrameError(f"record cut short at byte {pos}")
        opcode, length = _unpack_head(head)
        if length > limit:
            raise FrameError(f"record length {length} exceeds limit {limit}")
        at, pos = pos, pos + 9 + length
        if opcode == OP_MESSAGE or (opcode == OP_CHUNK and at not in skip):
            content = read(length)
            if len(content) < length:
                raise FrameError(f"record cut short at byte {at}")
            if opcode == OP_MESSAGE:
                if length >= 22 and _unpack_channel(content)[0] == channel:
                    yield content[22:]
                continue
            try:
                found = _chunk_messages(content, channel, unzstd)
            except FrameError:
                continue  # an unreadable snapshot; a lost batch is a seq gap the caller's chain check sees
            yield from found
        else:
            seek(length, 1)


def _chunk_messages(content: bytes, channel: int, unzstd: zstandard.ZstdDecompressor) -> list[bytes]:
    """The data of the messages on ``channel`` in a chunk record's content (an uncompressed one-message chunk,
    the usual small append, is read without copying its records twice)."""
    if len(content) < _CHUNK_FIXED:
        raise FrameError("chunk header cut short")
    uncompressed = _unpack_clen(content, _CHUNK_FIXED - 4)[0] == 0
    if uncompressed and len(content) >= _CHUNK_FIXED + 8 + MESSAGE_OVERHEAD:
        records = memoryview(content)[_CHUNK_FIXED + 8 :]
        opcode, length = _unpack_head(records[:9])
        if opcode == OP_MESSAGE and 9 + length == len(records) and length >= 22:
            return [bytes(records[31:])] if _unpack_channel(records, 9)[0] == channel else []
    opened = chunk_records(content, False, unzstd)[2]
    return [data for ch, _, _, _, data in inner_messages(opened) if ch == channel]


def messages_until(f: BinaryIO, channel: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(sequence, data) of each Message on ``channel`` from the file's position up to byte ``end``."""
    pos = f.tell()
    while pos < end:
        head = f.read(9)
        if len(head) < 9:
            raise FrameError(f"record cut short at byte {pos}")
        opcode, length = struct.unpack("<BQ", head)
        if pos + 9 + length > end or length < 2:
            raise FrameError(f"record at byte {pos} runs past the data")
        if opcode == OP_MESSAGE:
            content = f.read(length)
            ch, seq = struct.unpack_from("<HI", content)
            if ch == channel and length >= 22:
                yield seq, content[22:]
        elif opcode == OP_CHUNK:
            for ch, seq, _, _, data in inner_messages(chunk_records(f.read(length), False)[2]):
                if ch == channel:
                    yield seq, data
        else:
            f.seek(length, 1)
        pos += 9 + length


def first_message(f: BinaryIO, offset: int, limit: int) -> tuple[int, int, bytes]:
    """(channel, sequence, data) of the message record at ``offset``, or of the first message of the chunk."""
    f.seek(offset)
    head = f.read(9)
    if len(head) < 9:
        raise FrameError(f"record cut short at byte {offset}")
    opcode, length = struct.unpack("<BQ", head)
    if length > limit:
        raise FrameError(f"record length {length} exceeds limit {limit}")
    content = f.read(length)
    if len(content) < length:
        raise FrameError(f"record cut short at byte {offset}")
    if opcode == OP_MESSAGE and length >= 22:
        ch, seq = struct.unpack_from("<HI", content)
        return ch, seq, content[22:]
    if opcode == OP_CHUNK:
        for ch, seq, _, _, data in inner_messages(chunk_records(content, True)[2]):
            return ch, seq, data
    raise FrameError(f"no message at byte {offset}")
