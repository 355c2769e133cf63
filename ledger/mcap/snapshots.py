"""Snapshots stored as deltas: most snapshots are a zstd delta against an earlier full ("key") snapshot.

Measured on a long mission (XL, seed 42): a snapshot is the whole folded state (~2 MB of JSON) and consecutive
ones share most of it (the world belief grids never change between them), so each full snapshot, even
zstd-compressed in its chunk, repeated ~280 KB, 9 MB of a 13 MB ledger. A delta is the snapshot's message
compressed by zstd with the key snapshot's message as its dictionary (raw content, checksummed frame): a few
tens of KB.

Decision: every ``KEY_EVERY``-th snapshot a writer stores (and the first after a reopen) is a key, a plain
JSON message on the snapshot channel that any tool reads; the others are JSON messages on
``/forestboard/snapshot_delta`` (``DeltaRecord``: version, head_hash, state_digest, the key's byte offset, the
delta as base64, which the zstd chunk holding it packs back to ~its binary size). Reading one costs at most
two records: the delta and its key. Deltas are caches like snapshots: one whose key is unreadable is skipped
and reported, never damage to the chain.
"""

from __future__ import annotations

from collections.abc import Callable

import msgspec
import zstandard

from ..envelope import Snapshot

DELTA_TOPIC = "/forestboard/snapshot_delta"
DELTA_SCHEMA_NAME = "forestboard.LedgerSnapshotDelta"
KEY_EVERY = 8
DELTA_SCHEMA: bytes = msgspec.json.Encoder(order="deterministic").encode(
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": DELTA_SCHEMA_NAME,
        "description": "A snapshot (version, head_hash, state_digest as on the snapshot channel) stored as a "
        "zstd frame compressed with the full snapshot message at byte offset `base` (a key snapshot) as its "
        "raw dictionary; `delta` is that frame, base64.",
        "type": "object",
        "required": ["version", "head_hash", "state_digest", "base", "delta"],
        "properties": {
            "version": {"type": "integer", "minimum": 0},
            "head_hash": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
            "state_digest": {"type": "string"},
            "base": {"type": "integer", "minimum": 0},
            "delta": {"type": "string", "contentEncoding": "base64"},
        },
        "additionalProperties": False,
    }
)


class DeltaRecord(msgspec.Struct, frozen=True):
    """One message on the delta channel (field order is the JSON's; bytes are base64 in JSON)."""

    version: int
    head_hash: str
    state_digest: str
    base: int
    delta: bytes


_encoder = msgspec.json.Encoder()
_decoder = msgspec.json.Decoder(DeltaRecord)


class DeltaWriter:
    """A writer's choice for each snapshot: a key (None) or the delta message against the last key."""

    def __init__(self, resume: tuple[int, bytes, int] | None = None) -> None:
        """``resume``: (offset, message, deltas since) of the last key of a file reopened to append."""
        self._key: tuple[int, zstandard.ZstdCompressor] | None = None
        self._since_key = 0
        if resume is not None:
            self.keyed(resume[0], resume[1])
            self._since_key = resume[2]

    def delta(self, snapshot: Snapshot, data: bytes) -> bytes | None:
        """The delta-channel message for ``snapshot`` (snapshot-channel message ``data``); None for a key."""
        if self._key is None or self._since_key + 1 >= KEY_EVERY:
            return None
        offset, compressor = self._key
        frame = compressor.compress(data)
        self._since_key += 1
        record = DeltaRecord(snapshot.version, snapshot.head_hash, snapshot.state_digest, offset, frame)
        return _encoder.encode(record)

    def keyed(self, offset: int, data: bytes) -> None:
        """A key snapshot message ``data`` was written at byte ``offset``."""
        self._key = (offset, zstandard.ZstdCompressor(level=3, dict_data=_as_dict(data), write_checksum=True))
        self._since_key = 0


def decode_delta(data: bytes) -> DeltaRecord:
    """A delta-channel message; msgspec errors if malformed."""
    return _decoder.decode(data)


def expand(record: DeltaRecord, read_key: Callable[[int], bytes]) -> bytes:
    """The full snapshot-channel message a delta stands for; ``read_key(offset)`` reads the key's message.
    ValueError if the key or the frame does not fit."""
    try:
        base = _as_dict(read_key(record.base))
        return zstandard.ZstdDecompressor(dict_data=base).decompress(record.delta)
    except zstandard.ZstdError as e:
        raise ValueError(f"snapshot delta does not expand ({e})") from None


def _as_dict(data: bytes) -> zstandard.ZstdCompressionDict:
    return zstandard.ZstdCompressionDict(data, dict_type=zstandard.DICT_TYPE_RAWCONTENT)
