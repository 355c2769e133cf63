"""What a verifying pass over a ledger file makes of each message, whatever framing carried it.

The MCAP store's scan parses records and hands each ledger, snapshot or seal message here with its byte range.
A batch must decode, fit its message header and extend the chain; a snapshot that does not fit the chain is
ignored (a cache); a seal must decode and seal an event already read. The first record that fails marks where
damage starts (``Recovery``): nothing from it on is kept, and a reopen for append cuts the file there.
"""

from __future__ import annotations

from typing import Protocol

import msgspec

from .chain import ChainVerifier, Recovery
from .codec import LedgerBatch, decode_batch, decode_snapshot
from .index import Index, Stats
from .seal_channel import SealRecord, decode_seal
from .snapshot_delta import decode_delta

SEQ_MASK = 0xFFFFFFFF  # a message's ``sequence`` is 32 bits: the seq it starts at, mod 2**32


class MessageLike(Protocol):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


class ScanTally:
    """The chain, index, statistics, seals and recovery report a verifying pass builds, message by message."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.index = Index()
        self.recovery = Recovery(0)
        self.stats = Stats()
        self.seals: list[SealRecord] = []
        self.key_offsets: set[int] = set()  # snapshots a delta may be based on
        self.last_key: tuple[int, bytes, int] | None = None  # offset, message, deltas since: a writer resumes it
        self._verifier = ChainVerifier()
        self._data_ended = False

    def _damage(self, offset: int, reason: str, bad_seq: bool = True) -> None:
        if self.recovery.reason is None:
            self.recovery.damage_offset = offset
            self.recovery.reason = reason
            self.recovery.first_bad_seq = self._verifier.count if bad_seq else None

    def _torn(self, start: int, size: int, detail: str) -> None:
        if self._data_ended:
            self._damage(self.index.data_end, f"summary section damaged ({detail})", bad_seq=False)
        elif start >= size:
            self._damage(start, "ledger was not closed (file ends after a whole record); recovered by a full scan",
                         bad_seq=False)
        else:
            self._damage(start, f"torn or unreadable record at byte {start} ({detail})")

    def _take_batch(self, rec: MessageLike, start: int, end: int) -> bool:
        v = self._verifier
        first, head = v.count, v.head
        try:
            envs = decode_batch(rec.data)
        except (msgspec.DecodeError, msgspec.ValidationError) as e:
            self._damage(start, f"batch at byte {start} does not decode ({e})")
            return False
        reason = _frame_problem(rec, envs, first)
        if reason is None:
            reason = v.extend(envs)
            if reason is not None:
                reason = f"seq {v.count}: {reason}"
        if reason is not None:
            v.reset(first, head)
            self._damage(start, f"batch at byte {start} fails the chain check ({reason})")
            return False
        self.index.add_batch(first, len(envs), start, v.head, envs[0].log_time, end)
        self.stats.add(rec.channel_id, rec.log_time)
        return True

    def _take_seal(self, rec: MessageLike, start: int, end: int) -> bool:
        try:
            self.seals.append(decode_seal(rec.data, rec.sequence, self._verifier.count))
        except ValueError as e:
            self._damage(start, f"seal at byte {start} {e}")
            return False
        self.stats.add(rec.channel_id, rec.log_time)
        self.index.data_end = end
        return True

    def _take_snapshot(self, rec: MessageLike, start: int, end: int) -> None:
        self.stats.add(rec.channel_id, rec.log_time)
        try:
            snap = decode_snapshot(rec.data)
            self._fits(rec, snap.version, snap.head_hash)
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as e:
            self.recovery.snapshots_ignored.append(f"snapshot at byte {start}: {e}")
            self.index.data_end = end
            return
        self.key_offsets.add(start)
        self.last_key = (start, bytes(rec.data), 0)
        self.index.add_snapshot(snap.version, start, snap.state_digest, end)

    def _take_delta(self, rec: MessageLike, start: int, end: int) -> None:
        """A snapshot stored as a delta: its fields must fit the chain and its key be a snapshot already read
        (the delta itself is expanded, and checked by its frame checksum, when it is read)."""
        self.stats.add(rec.channel_id, rec.log_time)
        try:
            delta = decode_delta(rec.data)
            self._fits(rec, delta.version, delta.head_hash)
            if delta.base not in self.key_offsets:
                raise ValueError(f"its key (byte {delta.base}) is no snapshot read before it")
        except (msgspec.DecodeError, msgspec.ValidationError, ValueError) as e:
            self.recovery.snapshots_ignored.append(f"snapshot delta at byte {start}: {e}")
            self.index.data_end = end
            return
        if self.last_key is not None and self.last_key[0] == delta.base:
            self.last_key = (delta.base, self.last_key[1], self.last_key[2] + 1)
        self.index.add_snapshot(delta.version, start, delta.state_digest, end)

    def _fits(self, rec: MessageLike, version: int, head_hash: str) -> None:
        if version > self._verifier.count or rec.sequence != version & SEQ_MASK:
            raise ValueError(f"version {version} does not fit the ledger at this point")
        if version == self._verifier.count and head_hash != self._verifier.head:
            raise ValueError(f"head_hash does not match the chain at version {version}")


def _frame_problem(rec: MessageLike, envs: LedgerBatch, first: int) -> str | None:
    if not envs:
        return "empty batch"
    if rec.sequence != first & SEQ_MASK or rec.log_time != envs[0].log_time or rec.publish_time != rec.log_time:
        return "message header disagrees with its events"
    return None
