"""Append-only, hash-chained event ledger: envelopes, canonical codec, stores (memory, MCAP) with the
governor's seals beside the chain, and the one module that signs (``ledger.trust``, imported on its own).
Imports nothing of the project."""

from .chain import ChainCheck, seal, verify_chain
from .codec import LedgerBatch, batch_schema, canonical_bytes, decode_batch, encode_batch
from .envelope import GENESIS_HASH, Envelope, Head, PendingEvent, Recovery, Snapshot
from .errors import (
    ChainBroken,
    CorruptLedger,
    HeadMismatch,
    InvalidEvent,
    LedgerError,
    LedgerExists,
    LedgerFileMissing,
    LedgerUnwritable,
    NotALedger,
)
from .mcap.layout import BATCH_SCHEMA_NAME, LEDGER_TOPIC, SNAPSHOT_TOPIC
from .mcap.seals import SEAL_TOPIC
from .mcap.store import MCAPStore, open_ledger
from .store import LedgerStore, MemoryStore

__all__ = [
    "BATCH_SCHEMA_NAME",
    "GENESIS_HASH",
    "LEDGER_TOPIC",
    "SEAL_TOPIC",
    "SNAPSHOT_TOPIC",
    "ChainBroken",
    "ChainCheck",
    "CorruptLedger",
    "Envelope",
    "Head",
    "HeadMismatch",
    "InvalidEvent",
    "LedgerBatch",
    "LedgerError",
    "LedgerExists",
    "LedgerFileMissing",
    "LedgerStore",
    "LedgerUnwritable",
    "MCAPStore",
    "MemoryStore",
    "NotALedger",
    "PendingEvent",
    "Recovery",
    "Snapshot",
    "batch_schema",
    "canonical_bytes",
    "decode_batch",
    "encode_batch",
    "open_ledger",
    "seal",
    "verify_chain",
]
