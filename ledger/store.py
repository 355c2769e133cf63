"""The store contract every ledger backend meets, and the in-memory reference implementation.

A store is append-only and has a single writer: ``append`` is conditional on the head the writer last saw, so
a second writer (or a writer working from a stale view) is refused with ``HeadMismatch`` and nothing is
written. One call is one atomic batch. Snapshots sit beside the chain as caches: the store keeps and returns
them but never interprets their state. Seals (the governor's signatures, see ``mcap.seals``) sit beside the
chain too, in the order they were put, checked only for shape and place. ``MemoryStore`` is the behaviour the
MCAP store is tested against.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Protocol, Self, runtime_checkable

from .chain import seal_batch
from .codec import LedgerBatch, is_json
from .envelope import GENESIS_HASH, Envelope, Head, PendingEvent, Snapshot
from .errors import HeadMismatch, LedgerError
from .mcap.seals import SealRecord, as_seals, keys_of, seal_record

if TYPE_CHECKING:
    from .trust import Seal


@runtime_checkable
class LedgerStore(Protocol):
    """An append-only, hash-chained event store with snapshot caches."""

    def head(self) -> Head:
        """Count of events and the hash of the last one (GENESIS_HASH when empty)."""
        ...

    def append(self, events: Sequence[PendingEvent], expected_head: str) -> LedgerBatch:
        """Seal and durably write ``events`` as one batch if the head is ``expected_head``; else HeadMismatch.

        The batch returned carries the exact ledger-channel bytes of what was written."""
        ...

    def read(self, start: int = 0, stop: int | None = None) -> Iterator[Envelope]:
        """Envelopes with ``start <= seq < stop`` in seq order."""
        ...

    def put_snapshot(self, snapshot: Snapshot) -> None:
        """Store a snapshot of the state after ``snapshot.version`` events."""
        ...

    def snapshot_at_or_before(self, version: int) -> Snapshot | None:
        """The newest readable snapshot with ``snapshot.version <= version``."""
        ...

    def snapshots(self) -> list[tuple[int, str]]:
        """(version, state_digest) of every stored snapshot, by version."""
        ...

    def put_seal(self, seal: Seal, key: str) -> None:
        """Durably store the governor's `seal` (made by public key `key`, hex) on an event already stored."""
        ...

    def seals(self) -> list[tuple[Seal, str]]:
        """(seal, key) of every stored seal, in the order they were stored."""
        ...

    def seal_keys(self) -> dict[str, int]:
        """How many stored seals each public key made (a summary that does not load the signing library)."""
        ...

    def close(self) -> None:
        """Release the store; a file store writes its index."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...


def check_snapshot(snapshot: Snapshot, head: Head, hash_at: str | None) -> None:
    """Refuse a snapshot that claims a version past the head, a different chain hash, or non-JSON state."""
    if not 0 <= snapshot.version <= head.count:
        raise LedgerError(f"snapshot version {snapshot.version} outside the ledger [0, {head.count}]")
    if hash_at is not None and snapshot.head_hash != hash_at:
        raise LedgerError(f"snapshot at version {snapshot.version} names head {snapshot.head_hash[:12]}…, "
                          f"the chain has {hash_at[:12]}…")
    if not is_json(bytes(snapshot.state)):
        raise LedgerError(f"snapshot at version {snapshot.version}: state is not JSON")


def check_range(start: int, stop: int | None, count: int) -> int:
    """The effective stop of a read of [start, stop) over ``count`` events."""
    if start < 0 or (stop is not None and stop < 0):
        raise LedgerError(f"read range [{start}, {stop}) must be non-negative")
    return count if stop is None else min(stop, count)


class MemoryStore:
    """The reference LedgerStore: a list of envelopes, a sorted list of snapshots and a list of seals."""

    def __init__(self) -> None:
        self._events: list[Envelope] = []
        self._seals: list[SealRecord] = []
        self._snap_versions: list[int] = []
        self._snaps: list[Snapshot] = []
        self._closed = False

    def head(self) -> Head:
        """Count of events and the hash of the last one."""
        return Head(len(self._events), self._events[-1].hash if self._events else GENESIS_HASH)

    def append(self, events: Sequence[PendingEvent], expected_head: str) -> LedgerBatch:
        """Seal and keep ``events`` as one batch if the head is ``expected_head``."""
        self._check_open()
        head = self.head()
        if expected_head != head.hash:
            raise HeadMismatch(expected_head, head.hash)
        sealed = seal_batch(events, head.count, head.hash)
        self._events.extend(sealed)
        return sealed

    def read(self, start: int = 0, stop: int | None = None) -> Iterator[Envelope]:
        """Envelopes with ``start <= seq < stop``."""
        end = check_range(start, stop, len(self._events))
        return iter(self._events[start:end])

    def put_snapshot(self, snapshot: Snapshot) -> None:
        """Keep ``snapshot``, replacing any earlier one at the same version."""
        self._check_open()
        v = snapshot.version
        at = self._events[v - 1].hash if 0 < v <= len(self._events) else GENESIS_HASH if v == 0 else None
        check_snapshot(snapshot, self.head(), at)
        i = bisect.bisect_left(self._snap_versions, v)
        if i < len(self._snap_versions) and self._snap_versions[i] == v:
            self._snaps[i] = snapshot
        else:
            self._snap_versions.insert(i, v)
            self._snaps.insert(i, snapshot)

    def snapshot_at_or_before(self, version: int) -> Snapshot | None:
        """The newest snapshot with ``snapshot.version <= version``."""
        i = bisect.bisect_right(self._snap_versions, version)
        return self._snaps[i - 1] if i else None

    def snapshots(self) -> list[tuple[int, str]]:
        """(version, state_digest) of every snapshot."""
        return [(s.version, s.state_digest) for s in self._snaps]

    def put_seal(self, seal: Seal, key: str) -> None:
        """Keep `seal` (by public key `key`) after the seals before it."""
        self._check_open()
        self._seals.append(seal_record(seal, key, len(self._events)))

    def seals(self) -> list[tuple[Seal, str]]:
        """(seal, key) of every seal, in the order they were put."""
        return as_seals(self._seals)

    def seal_keys(self) -> dict[str, int]:
        """How many seals each public key made."""
        return keys_of(self._seals)

    def close(self) -> None:
        """Refuse further writes."""
        self._closed = True

    def _check_open(self) -> None:
        if self._closed:
            raise LedgerError("ledger store is closed")

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
