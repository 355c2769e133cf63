"""The values a ledger holds: what a writer hands in, what the ledger seals, what a snapshot caches, and what
opening a file found (its recovery).

All are frozen msgspec Structs so they can be hashed, compared and encoded without surprises. The ledger never
reads the clock: ``log_time`` is supplied by the caller, so two runs with the same inputs write the same
bytes.
"""

from __future__ import annotations

import msgspec

GENESIS_HASH = "0" * 64


class PendingEvent(msgspec.Struct, frozen=True):
    """An event a writer asks the ledger to append: its kind, canonical JSON object bytes and time (ns)."""

    kind: str
    payload: bytes
    log_time: int


class Envelope(msgspec.Struct, frozen=True, kw_only=True, gc=False):
    """A sealed event: its place in the chain (``seq``, ``prev_hash``) and its own hex sha256 ``hash``."""

    seq: int
    kind: str
    log_time: int
    payload: msgspec.Raw
    prev_hash: str
    hash: str


class Head(msgspec.Struct, frozen=True):
    """The tip of a chain: ``count`` events (so the next seq is ``count``) ending in ``hash``."""

    count: int
    hash: str


class Snapshot(msgspec.Struct, frozen=True, kw_only=True):
    """A cache of the folded state after ``version`` events; ``state`` is JSON the ledger never interprets."""

    version: int
    head_hash: str
    state_digest: str
    state: msgspec.Raw


class Recovery(msgspec.Struct):
    """What opening a ledger file found: the intact prefix, where damage starts, snapshots that were skipped.

    ``reason`` is None only for a cleanly closed, undamaged file. ``damage_offset`` is the byte offset where
    the valid prefix ends (the file is good before it). ``index_used`` says the file was opened through its
    summary index instead of a full scan.
    """

    intact_events: int
    first_bad_seq: int | None = None
    damage_offset: int | None = None
    reason: str | None = None
    snapshots_ignored: list[str] = msgspec.field(default_factory=list)
    index_used: bool = False
