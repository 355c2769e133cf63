"""The seal channel of a ledger file: one JSON message per seal, ``{"seq", "hash", "sig", "key"}``.

A seal is the governor's Ed25519 signature over the (seq, hash) of the last event of a batch (``trust.Seal``);
``key`` is the public key (hex) that made it, so a file tells whose seals it holds even to a reader without
keys. Seals sit beside the chain, never inside the hashed events: a ledger's head hash is the same signed or
not. The store only keeps seals in file order and checks their shape and place (a seal follows the batch it
seals: its seq is below the event count at that point); whether a seal is valid, and by whom, is the replay
layer's question (``replay.authorship``), answered against a key the reader trusts.

Nothing here imports the signing library: a ledger that is only read never loads it.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

import msgspec

from ..errors import LedgerError

if TYPE_CHECKING:
    from ..trust import Seal

SEAL_TOPIC = "/forestboard/seal"
SEAL_SCHEMA_NAME = "forestboard.LedgerSeal"
SEAL_SCHEMA: bytes = msgspec.json.Encoder(order="deterministic").encode(
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SEAL_SCHEMA_NAME,
        "description": "The governor's Ed25519 signature over the ledger up to seq (whose event hash is "
        "hash); key is the signer's public key, hex.",
        "type": "object",
        "required": ["seq", "hash", "sig", "key"],
        "properties": {
            "seq": {"type": "integer", "minimum": 0},
            "hash": {"type": "string"},
            "sig": {"type": "string"},
            "key": {"type": "string"},
        },
    }
)
_HEX = re.compile(r"[0-9a-f]*")


class SealRecord(msgspec.Struct, frozen=True):
    """One message on the seal channel (field order is the JSON's)."""

    seq: int
    hash: str
    sig: str
    key: str


_encoder = msgspec.json.Encoder()
_decoder = msgspec.json.Decoder(SealRecord)


def _hex(value: str, n: int) -> bool:
    return len(value) == n and _HEX.fullmatch(value) is not None


def seal_record(seal: Seal, key: str, count: int) -> SealRecord:
    """The record to store for `seal` made by public key `key` (hex) on a ledger of `count` events;
    LedgerError (one line) if it is malformed or seals no stored event."""
    if not 0 <= seal.seq < count:
        raise LedgerError(f"seal on seq {seal.seq} seals no stored event (the ledger holds {count})")
    for name, value, n in (("hash", seal.hash, 64), ("sig", seal.sig, 128), ("key", key, 64)):
        if not isinstance(value, str) or not _hex(value, n):
            raise LedgerError(f"seal on seq {seal.seq}: {name} is not {n} lowercase hex digits")
    return SealRecord(seal.seq, seal.hash, seal.sig, key)


def encode_seal(rec: SealRecord) -> bytes:
    """The seal-channel message of `rec`."""
    return _encoder.encode(rec)


def decode_seal(data: bytes | memoryview, sequence: int, count: int) -> SealRecord:
    """A seal message read back; ValueError if it does not decode, or does not fit the ledger at this point
    (its seq is not below `count`, or the message header's `sequence` is not its seq mod 2**32)."""
    try:
        rec = _decoder.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError) as err:
        raise ValueError(f"does not decode ({err})") from None
    if not 0 <= rec.seq < count:
        raise ValueError(f"seals seq {rec.seq}, past the {count} events before it")
    if sequence != rec.seq & 0xFFFFFFFF:
        raise ValueError("message header disagrees with its seal")
    return rec


def as_seals(records: list[SealRecord]) -> list[tuple[Seal, str]]:
    """(Seal, key) pairs of stored records, in file order."""
    if not records:
        return []
    from ..trust import Seal

    return [(Seal(seq=r.seq, hash=r.hash, sig=r.sig), r.key) for r in records]


def keys_of(records: list[SealRecord]) -> dict[str, int]:
    """How many of `records` each public key made, by key."""
    out: dict[str, int] = {}
    for r in records:
        out[r.key] = out.get(r.key, 0) + 1
    return dict(sorted(out.items()))
