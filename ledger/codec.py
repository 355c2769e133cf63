"""Canonical bytes for hashing, and the JSON messages written to the MCAP channels.

Hashing needs one byte string per event that no dict order, float repr or whitespace choice can change. The
body ``{seq, kind, log_time, payload}`` is encoded by msgspec with ``order="deterministic"``; as a Struct its
fields come out in declaration order, and the payload (already canonical JSON from the caller) is embedded
verbatim as ``msgspec.Raw``. So the canonical bytes of an event are exactly::

    {"seq":<int>,"kind":<json string>,"log_time":<int>,"payload":<payload bytes>}

with no whitespace. A ledger message on the MCAP channel is ``{"events":[<envelope>, ...]}`` where each
envelope is ``{"seq","kind","log_time","payload","prev_hash","hash"}`` with the payload again embedded
verbatim as a JSON object, so any JSON tool reads every event; decoding it back yields the payload's exact
bytes for re-hashing.

That message is also what the governor publishes on the bus, so a batch is framed once: ``LedgerBatch`` holds
the envelopes together with the exact bytes that frame them — the bytes the store wrote when it sealed them,
or the bytes a reader received — and the bus carries those bytes unchanged. Only envelopes read back one by
one (a re-announced epoch) are framed again, by the same encoder.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import overload

import msgspec

from .envelope import Envelope, Snapshot

_canonical = msgspec.json.Encoder(order="deterministic")
encode_canonical = _canonical.encode
_raw_decoder = msgspec.json.Decoder(msgspec.Raw)
validate_json = _raw_decoder.decode


class Body(msgspec.Struct, gc=False):
    """What an event's hash commits to (everything but the hashes themselves)."""

    seq: int
    kind: str
    log_time: int
    payload: msgspec.Raw


class _Frame(msgspec.Struct, frozen=True):
    """The wire shape of a ledger-channel message (see BATCH_SCHEMA)."""

    events: list[Envelope]


class LedgerBatch(Sequence[Envelope]):
    """The envelopes of one append, in seq order, with the exact bytes of their ledger-channel message."""

    __slots__ = ("events", "frame")

    def __init__(self, events: Sequence[Envelope], frame: bytes | None = None) -> None:
        self.events: tuple[Envelope, ...] = tuple(events)
        self.frame: bytes = frame if frame is not None else _batch_encoder.encode(_Frame(list(self.events)))

    def __len__(self) -> int:
        return len(self.events)

    @overload
    def __getitem__(self, index: int) -> Envelope: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[Envelope]: ...
    def __getitem__(self, index: int | slice) -> Envelope | Sequence[Envelope]:
        return self.events[index]

    def __iter__(self) -> Iterator[Envelope]:
        return iter(self.events)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, LedgerBatch):
            return self.events == other.events
        if isinstance(other, (list, tuple)):
            return list(self.events) == list(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # unhashable like a list; typeshed declares a method

    def __repr__(self) -> str:
        return f"LedgerBatch({len(self.events)} events)"


def canonical_bytes(seq: int, kind: str, log_time: int, payload: msgspec.Raw) -> bytes:
    """The exact bytes hashed for an event (layout in the module docstring)."""
    return encode_canonical(Body(seq, kind, log_time, payload))


def is_json(data: bytes) -> bool:
    """True when ``data`` is one JSON value."""
    try:
        _raw_decoder.decode(data)
    except msgspec.DecodeError:
        return False
    return True


_batch_encoder = msgspec.json.Encoder()
_batch_decoder = msgspec.json.Decoder(_Frame)
_snapshot_decoder = msgspec.json.Decoder(Snapshot)


def encode_batch(envelopes: Sequence[Envelope]) -> bytes:
    """The ledger-channel message for ``envelopes``: the frame they came with, else a new encoding."""
    if isinstance(envelopes, LedgerBatch):
        return envelopes.frame
    return _batch_encoder.encode(_Frame(list(envelopes)))


def decode_batch(data: bytes) -> LedgerBatch:
    """The batch of one ledger-channel message; ``msgspec.DecodeError`` (or ValidationError) if malformed."""
    return LedgerBatch(_batch_decoder.decode(data).events, bytes(data))


def encode_snapshot(snapshot: Snapshot) -> bytes:
    """The snapshot-channel message."""
    return _batch_encoder.encode(snapshot)


def decode_snapshot(data: bytes) -> Snapshot:
    """A snapshot back from its message; raises ``msgspec.DecodeError`` if malformed."""
    return _snapshot_decoder.decode(data)


_HEX64 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}


def batch_schema(payload: dict[str, object] | None = None, defs: dict[str, object] | None = None) -> bytes:
    """The ledger channel's JSON schema (draft 2020-12): the batch frame, each envelope's ``payload``
    described by ``payload`` (any object by default) with ``defs`` as the root's ``$defs`` for its
    references."""
    envelope = {
        "type": "object",
        "required": ["seq", "kind", "log_time", "payload", "prev_hash", "hash"],
        "properties": {
            "seq": {"type": "integer", "minimum": 0},
            "kind": {"type": "string", "minLength": 1},
            "log_time": {"type": "integer", "minimum": 0},
            "payload": payload if payload is not None else {"type": "object"},
            "prev_hash": _HEX64,
            "hash": _HEX64,
        },
        "additionalProperties": False,
    }
    schema: dict[str, object] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "forestboard.LedgerBatch",
        "description": "Events of one ledger append, hash-chained: "
        "hash = sha256(prev_hash || canonical body).",
        "type": "object",
        "required": ["events"],
        "properties": {"events": {"type": "array", "minItems": 1, "items": envelope}},
        "additionalProperties": False,
    }
    if defs:
        schema["$defs"] = defs
    return _canonical.encode(schema)


BATCH_SCHEMA: bytes = batch_schema()
SNAPSHOT_SCHEMA: bytes = _canonical.encode(
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "forestboard.LedgerSnapshot",
        "description": "Cached folded state after `version` events; a cache, never the truth.",
        "type": "object",
        "required": ["version", "head_hash", "state_digest", "state"],
        "properties": {
            "version": {"type": "integer", "minimum": 0},
            "head_hash": _HEX64,
            "state_digest": {"type": "string"},
            "state": {},
        },
        "additionalProperties": False,
    }
)
