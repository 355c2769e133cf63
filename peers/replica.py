"""A robot peer's verified replica of the ledger, stored compactly.

A peer checks every envelope it takes into its replica (governor.fold.ledger_fold's EnvelopeReader: chain and event
decoding), but after that it reads an envelope again only rarely — to tell a re-announced EpochStarted from a
rewritten one, to serve or debug. So the replica keeps what it was handed rather than decoded objects: the ledger
frames it received (the exact bytes of each publication or range reply; on the in-memory bus every subscriber
is handed the same bytes object, so in-process peers share them, while a peer process holds its own) and, per
seq, the 32-byte hash of the verified envelope in one bytearray. An envelope is decoded from its frame when it is
asked for. A frame is kept only while it holds an envelope the replica took in.

In-process peers are handed the very same frame bytes, so they may also share the decoding of a frame
(`DecodedFrames`): the envelopes and the events in them are decoded once for all, while each peer still checks
the hash chain of every envelope itself. Decoding is a pure function of the bytes, so a shared result is the one
each peer would have made; an envelope that does not decode is never cached, and each peer refuses it itself.
"""

from __future__ import annotations

import threading
from array import array
from bisect import bisect_right
from collections import OrderedDict

import msgspec

from governor.events import Event
from governor.fold.ledger_fold import decode_envelope
from ledger import Envelope, LedgerBatch
from ledger.trust import Seal


class _Frame(msgspec.Struct):
    """What a ledger publication and a range reply have in common: their envelopes, and the governor's seal over
    the last of them when the mission is signed (ledger.trust)."""

    events: list[Envelope]
    seal: Seal | None = None


_frame_decoder = msgspec.json.Decoder(_Frame)


class Replica:
    """The envelopes [0, len) a peer verified: their frames and one hash per seq."""

    __slots__ = ("_firsts", "_frames", "_hashes")

    def __init__(self) -> None:
        self._frames: list[bytes] = []
        self._firsts = array("q")  # seq of the first envelope each kept frame contributed
        self._hashes = bytearray()

    def __len__(self) -> int:
        return len(self._hashes) // 32

    def append(self, env: Envelope, frame: bytes) -> None:
        """Take in verified envelope `env` (the next seq), which arrived in `frame`."""
        if env.seq != len(self):
            raise ValueError(f"replica holds {len(self)} envelopes; cannot append seq {env.seq}")
        if not self._frames or self._frames[-1] is not frame:
            self._frames.append(frame)
            self._firsts.append(env.seq)
        self._hashes += bytes.fromhex(env.hash)

    def hash(self, seq: int) -> str:
        """The hex hash of envelope `seq` (IndexError past the head)."""
        if not 0 <= seq < len(self):
            raise IndexError(seq)
        return self._hashes[32 * seq: 32 * seq + 32].hex()

    def identical(self, env: Envelope) -> bool:
        """Whether `env` is, field for field and byte for byte, the envelope the replica verified at its seq (a
        matching hash alone proves nothing: an envelope only claims its hash, and the payload could be swapped)."""
        if not 0 <= env.seq < len(self) or self._hashes[32 * env.seq: 32 * env.seq + 32] != bytes.fromhex(env.hash):
            return False
        held = self.envelope(env.seq)
        return (held.kind, held.log_time, bytes(held.payload), held.prev_hash) == (
            env.kind, env.log_time, bytes(env.payload), env.prev_hash)

    def envelope(self, seq: int) -> Envelope:
        """Envelope `seq`, decoded again from the frame it arrived in (IndexError past the head)."""
        if not 0 <= seq < len(self):
            raise IndexError(seq)
        frame = self._frames[bisect_right(self._firsts, seq) - 1]
        return next(e for e in _frame_decoder.decode(frame).events if e.seq == seq)

class DecodedFrames:
    """Ledger frames decoded once for every peer handed the same bytes object (the `size` most recent kept)."""

    def __init__(self, size: int = 64) -> None:
        self._size = size
        self._frames: OrderedDict[int, tuple[bytes, LedgerBatch, Seal | None, dict[int, Event]]] = OrderedDict()
        self._lock = threading.Lock()

    def batch(self, frame: bytes) -> tuple[LedgerBatch, Seal | None]:
        """The batch in `frame` and the seal it carries, if any (msgspec.DecodeError or ValidationError if the
        frame is no ledger publication)."""
        with self._lock:
            hit = self._frames.get(id(frame))
            if hit is not None and hit[0] is frame:
                return hit[1], hit[2]
        decoded = _frame_decoder.decode(frame)
        batch = LedgerBatch(decoded.events, frame)
        with self._lock:
            self._frames[id(frame)] = (frame, batch, decoded.seal, {})
            while len(self._frames) > self._size:
                self._frames.popitem(last=False)
        return batch, decoded.seal

    def event(self, frame: bytes, env: Envelope) -> Event:
        """The event in `env`, an envelope of `frame` (BadEnvelope if it is not the event it names)."""
        with self._lock:
            hit = self._frames.get(id(frame))
            events = hit[3] if hit is not None and hit[0] is frame else None
            event = events.get(env.seq) if events is not None else None
        if event is None:
            event = decode_envelope(env)
            if events is not None:
                with self._lock:
                    events[env.seq] = event
        return event
