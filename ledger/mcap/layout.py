"""The layout of a ledger file: the records the writer lays down and the verifying scan accepts, named once.

The preamble is the Header (profile ``forestboard``), two jsonschema Schemas (the ledger channel's, handed in
by the writer at ``create`` and describing its event kinds, else a generic one; the snapshot channel's), the
ledger and snapshot Channels (JSON) and a ``forestboard.ledger`` Metadata record that marks the file as ours
and holds the sha256 of the batch schema (a Schema record has no CRC). Each append call is one Message on
``/forestboard/ledger`` holding ``{"events":[...]}`` (its ``sequence`` the batch's first seq mod 2**32, its
log and publish time the first event's log_time), framed as its own Chunk record (``chunks``: zstd when big
enough, with the CRC of its records) followed by its MessageIndex, and flushed (``fsync=True`` adds an fsync).
Decision: one chunk per append, not mcap.Writer's buffered MiB chunks, because a buffered chunk holds accepted
events in memory that a crash loses; a crash still loses at most the chunk being written. Measured (XL seed
42): event batches compress 6.6x (27.1 -> 4.1 MB), and a chunk costs ~160 bytes of framing and index, which a
one-event append pays in full. Snapshots are chunks on ``/forestboard/snapshot`` (keys) or
``/forestboard/snapshot_delta`` (zstd deltas against a key, ``snapshots``: 58.9 MB of XL snapshots -> 4.0 MB);
seals uncompressed chunks on ``/forestboard/seal`` (``seals``). The seal and delta channels' Schema and
Channel records (``LAZY``) come right before each one's first message, so a file without seals or deltas has
neither.

At close a ``forestboard.ledger_index`` Metadata record (``index``: seq blocks and snapshots -> byte offsets,
head), DataEnd and the summary (a ChunkIndex per chunk, so mcap's seeking readers find every message) follow;
the summary's Metadata index points at our index. Files written before chunks (plain Message records) open and
read as they are, and an append reopen keeps their framing.
"""

from __future__ import annotations

import hashlib

from mcap.records import Channel, Schema

from ..codec import BATCH_SCHEMA, SNAPSHOT_SCHEMA
from .seals import SEAL_SCHEMA, SEAL_SCHEMA_NAME, SEAL_TOPIC
from .snapshots import DELTA_SCHEMA, DELTA_SCHEMA_NAME, DELTA_TOPIC

LEDGER_TOPIC = "/forestboard/ledger"
SNAPSHOT_TOPIC = "/forestboard/snapshot"
BATCH_SCHEMA_NAME = "forestboard.LedgerBatch"
SNAPSHOT_SCHEMA_NAME = "forestboard.LedgerSnapshot"
PROFILE = "forestboard"
LIBRARY = "forestboard.ledger/2"
MARK_NAME = "forestboard.ledger"
INDEX_NAME = "forestboard.ledger_index"
MARK = {"format": "forestboard.ledger", "format_version": "1", "ledger_topic": LEDGER_TOPIC,
        "snapshot_topic": SNAPSHOT_TOPIC, "hash": "sha256(prev_hash || canonical body)"}
SCHEMA_DIGEST_KEY = "batch_schema_sha256"
MAGIC = b"\x89MCAP0\r\n"
FOOTER_LEN = 9 + 20
SEQ_MASK = 0xFFFFFFFF  # a message's ``sequence`` is 32 bits: the seq (or version) it carries, mod 2**32

SNAPSHOT_SCHEMA_RECORD = Schema(id=2, name=SNAPSHOT_SCHEMA_NAME, encoding="jsonschema", data=SNAPSHOT_SCHEMA)
CHANNELS = (
    Channel(id=1, topic=LEDGER_TOPIC, message_encoding="json", metadata={}, schema_id=1),
    Channel(id=2, topic=SNAPSHOT_TOPIC, message_encoding="json", metadata={}, schema_id=2),
)
LEDGER_CH = CHANNELS[0].id
SNAPSHOT_CH = CHANNELS[1].id
SEAL_SCHEMA_RECORD = Schema(id=3, name=SEAL_SCHEMA_NAME, encoding="jsonschema", data=SEAL_SCHEMA)
SEAL_CHANNEL = Channel(id=3, topic=SEAL_TOPIC, message_encoding="json", metadata={}, schema_id=3)
DELTA_SCHEMA_RECORD = Schema(id=4, name=DELTA_SCHEMA_NAME, encoding="jsonschema", data=DELTA_SCHEMA)
DELTA_CHANNEL = Channel(id=4, topic=DELTA_TOPIC, message_encoding="json", metadata={}, schema_id=4)
LAZY = {
    SEAL_CHANNEL.id: (SEAL_SCHEMA_RECORD, SEAL_CHANNEL),
    DELTA_CHANNEL.id: (DELTA_SCHEMA_RECORD, DELTA_CHANNEL),
}
KNOWN_SCHEMAS = {
    SNAPSHOT_SCHEMA_NAME: SNAPSHOT_SCHEMA, SEAL_SCHEMA_NAME: SEAL_SCHEMA, DELTA_SCHEMA_NAME: DELTA_SCHEMA,
}


def schema_records(batch_schema: bytes) -> tuple[Schema, Schema]:
    """The preamble's two Schema records: the ledger channel's (``batch_schema``), the snapshot channel's."""
    batch = Schema(id=1, name=BATCH_SCHEMA_NAME, encoding="jsonschema", data=batch_schema)
    return batch, SNAPSHOT_SCHEMA_RECORD


def mark_for(batch_schema: bytes) -> dict[str, str]:
    """The mark of a new file: MARK and the digest of its batch schema (a schema record has no CRC)."""
    return {**MARK, SCHEMA_DIGEST_KEY: hashlib.sha256(batch_schema).hexdigest()}


def schema_matches_mark(batch_schema: bytes, digest: str | None) -> bool:
    """Whether the batch schema read is the one the mark's digest names (no digest: the generic schema)."""
    if digest is None:
        return batch_schema == BATCH_SCHEMA
    return hashlib.sha256(batch_schema).hexdigest() == digest
