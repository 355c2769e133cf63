"""The hash chain: sealing an event onto a head, and checking that a run of envelopes really is a chain.

``hash = sha256(bytes.fromhex(prev_hash) || canonical_bytes)`` (see codec). Each hash commits to every event
before it, so the chain is the integrity check of the whole ledger: an MCAP record has no checksum of its own,
and a torn or flipped record is caught here or nowhere. ``ChainVerifier`` is the incremental form used by the
stores while scanning a file; ``verify_chain`` is the one-shot form for auditors.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence

import msgspec

from .codec import Body, LedgerBatch, encode_canonical, validate_json
from .envelope import GENESIS_HASH, Envelope, PendingEvent
from .errors import InvalidEvent

_U64 = 1 << 64


def seal(seq: int, kind: str, log_time: int, payload: bytes, prev_hash: str) -> Envelope:
    """The envelope of ``payload`` sealed as event ``seq`` after ``prev_hash``; InvalidEvent on bad input."""
    return seal_batch([PendingEvent(kind, payload, log_time)], seq, prev_hash)[0]


def seal_batch(events: Sequence[PendingEvent], count: int, head_hash: str) -> LedgerBatch:
    """Seal ``events`` one by one onto the head (``count``, ``head_hash``), framed; InvalidEvent on bad input.

    The batch's ledger-channel message is built from the canonical bytes already made for hashing: the
    canonical body is formatted directly (ints in decimal, the kind as msgspec encodes it), which is byte for
    byte the codec's encoding; ``ChainVerifier`` recomputes it through msgspec, so any divergence fails every
    chain check. An envelope's JSON is that body with the two hashes appended before the closing brace,
    exactly what msgspec encodes for ``Envelope`` (same field order, no whitespace; a test holds them equal).
    """
    sealed: list[Envelope] = []
    framed: list[bytes] = []
    prev, prev_hex, seq = bytes.fromhex(head_hash), head_hash, count
    for event in events:
        kind, log_time, payload = event.kind, event.log_time, event.payload
        if not kind or not 0 <= log_time < _U64 or payload[:1] != b"{" or payload[-1:] != b"}":
            raise InvalidEvent(seq, _why_invalid(kind, log_time))
        try:
            validate_json(payload)
        except msgspec.DecodeError:
            raise InvalidEvent(seq, _why_invalid(kind, log_time)) from None
        raw = msgspec.Raw(payload)
        kind_json = _kind_json.get(kind) or _remember_kind(kind)
        body = b'{"seq":%d,"kind":%b,"log_time":%d,"payload":%b}' % (seq, kind_json, log_time, payload)
        prev = hashlib.sha256(prev + body).digest()
        digest = prev.hex()
        sealed.append(Envelope(seq=seq, kind=kind, log_time=log_time, payload=raw, prev_hash=prev_hex,
                               hash=digest))
        framed.append(b"%s,\"prev_hash\":\"%s\",\"hash\":\"%s\"}"
                      % (body[:-1], prev_hex.encode(), digest.encode()))
        prev_hex = digest
        seq += 1
    return LedgerBatch(sealed, b'{"events":[' + b",".join(framed) + b"]}")


_kind_json: dict[str, bytes] = {}


def _remember_kind(kind: str) -> bytes:
    encoded = encode_canonical(kind)
    if len(_kind_json) < 4096:
        _kind_json[kind] = encoded
    return encoded


def _why_invalid(kind: str, log_time: int) -> str:
    if not kind:
        return "empty kind"
    if not 0 <= log_time < _U64:
        return f"log_time {log_time} is not an unsigned 64-bit nanosecond count"
    return "payload is not one JSON object without surrounding whitespace"


class ChainCheck(msgspec.Struct):
    """Outcome of a chain check: how many envelopes verified, the head they reach, and the first failure."""

    valid_count: int
    head_hash: str
    first_bad_seq: int | None = None
    reason: str | None = None

    @property
    def ok(self) -> bool:
        """True when every envelope verified."""
        return self.reason is None


class ChainVerifier:
    """Checks envelopes against a running head (count, hash); a failed run leaves the head where it was."""

    __slots__ = ("_prev", "count", "head")

    def __init__(self, start_hash: str = GENESIS_HASH, start_seq: int = 0) -> None:
        self.count = start_seq
        self.head = start_hash
        try:
            self._prev: bytes | None = bytes.fromhex(start_hash)
        except ValueError:
            self._prev = None

    def extend(self, envelopes: Iterable[Envelope]) -> str | None:
        """Advance over ``envelopes``; on the first bad one stop and say why (``count`` is then its seq)."""
        count, head, prev = self.count, self.head, self._prev
        if prev is None:
            return "start hash is not a hex sha256"
        sha256, encode = hashlib.sha256, encode_canonical
        reason: str | None = None
        for env in envelopes:
            if env.seq != count:
                reason = f"expected seq {count}, found {env.seq}"
                break
            if env.prev_hash != head:
                reason = f"prev_hash {env.prev_hash[:12]}… does not match head {head[:12]}…"
                break
            h = sha256(prev)
            h.update(encode(Body(count, env.kind, env.log_time, env.payload)))
            digest = h.digest()
            hexed = digest.hex()
            if hexed != env.hash:
                reason = f"hash mismatch: recorded {env.hash[:12]}…, computed {hexed[:12]}…"
                break
            count, head, prev = count + 1, hexed, digest
        self.count, self.head, self._prev = count, head, prev
        return reason

    def reset(self, count: int, head: str) -> None:
        """Move the head back (to undo a partly verified batch)."""
        self.count, self.head, self._prev = count, head, bytes.fromhex(head)


def verify_chain(
    envelopes: Iterable[Envelope], start_hash: str = GENESIS_HASH, start_seq: int = 0
) -> ChainCheck:
    """Check ``envelopes`` against the chain from (``start_seq``, ``start_hash``), up to the first bad one."""
    verifier = ChainVerifier(start_hash, start_seq)
    reason = verifier.extend(envelopes)
    if reason is not None:
        return ChainCheck(verifier.count - start_seq, verifier.head, verifier.count, reason)
    return ChainCheck(verifier.count - start_seq, verifier.head)
