"""The ledger as a chunked, indexed MCAP file: read by mcap tools and Foxglove, recoverable after a crash.

``MCAPStore`` meets the store contract (``ledger.store``) over one file laid out as ``layout`` describes: the
``writer`` appends, the ``reader`` reads through the summary index, the verifying ``scan`` reads what a crash
left. Opening: in mode ``"r"`` with an intact footer, only the summary offsets, channels and our index are
read; without a trusted summary (a crash), the file is scanned in full: every chunk's CRC and every batch's
chain is checked, and the store holds the longest valid prefix of whole batches; ``recovery`` says where
damage starts; a snapshot that does not open is skipped as a lost cache. ``open_ledger`` always does the full
verifying scan. Mode ``"a"`` scans, cuts the file back to its verified prefix (damaged bytes are kept beside
it as ``<name>.damaged-<offset>``) and appends.
"""

from __future__ import annotations

import bisect
import os
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Literal, Self

from ..chain import seal_batch
from ..envelope import Recovery
from ..codec import BATCH_SCHEMA, LedgerBatch, encode_snapshot
from ..envelope import GENESIS_HASH, Envelope, Head, PendingEvent, Snapshot
from ..errors import CorruptLedger, HeadMismatch, LedgerError, LedgerExists, LedgerUnwritable
from ..files import fsync_dir, ledger_size, locked
from ..store import check_range, check_snapshot
from .index import Index
from .layout import LEDGER_CH
from .reader import read_indexed, read_seals, read_snapshot, stream
from .scan import Scan
from .seals import SealRecord, as_seals, encode_seal, keys_of, seal_record
from .writer import FileWriter, resume

if TYPE_CHECKING:
    from ..trust import Seal

Mode = Literal["r", "a"]


class MCAPStore:
    """A LedgerStore backed by one MCAP file (see the module docstring for layout and recovery)."""

    def __init__(self, path: str, index: Index, channels: tuple[int, int | None], recovery: Recovery,
                 writer: FileWriter | None = None, seals: list[SealRecord] | None = None) -> None:
        self.path = path
        self.recovery = recovery
        self._index = writer.index if writer is not None else index
        self._ledger_ch, self._seal_ch = channels
        self._seals = seals  # None: not read yet (a file opened through its index reads them on demand)
        self._writer = writer
        self._closed = False

    @classmethod
    def create(cls, path: str | os.PathLike[str], fsync: bool = False, batch_schema: bytes = BATCH_SCHEMA
               ) -> MCAPStore:
        """A new, empty ledger file at ``path``; refuses to overwrite an existing file. ``batch_schema`` is
        the ledger channel's JSON schema (the writer's own, describing its event kinds; a generic one by
        default)."""
        p = os.fspath(path)
        try:
            f = locked(open(p, "xb"), p)  # noqa: SIM115  # the writer keeps it open until close()
        except FileExistsError:
            raise LedgerExists(p) from None
        except OSError as err:  # a read-only folder, no permission, a path under a regular file
            raise LedgerUnwritable(p, err.strerror or str(err)) from None
        w = FileWriter(f, fsync, batch_schema=batch_schema)
        if fsync:
            fsync_dir(p)
        return cls(p, w.index, (LEDGER_CH, None), Recovery(0), w, [])

    @classmethod
    def open(cls, path: str | os.PathLike[str], mode: Mode = "r", fsync: bool = False) -> MCAPStore:
        """Open a ledger: "r" through its summary index when intact, else a full scan; "a" recovers, appends.

        In mode "r" a damaged file raises CorruptLedger (use ``open_ledger`` to read its valid prefix).
        """
        store = _guarded(cls._open, os.fspath(path), mode, fsync, False)
        if mode == "r" and store.recovery.first_bad_seq is not None:
            store.close()
            raise CorruptLedger(store.path, store.recovery)
        return store

    @classmethod
    def _open(cls, p: str, mode: Mode, fsync: bool, full_scan: bool) -> MCAPStore:
        if mode not in ("r", "a"):
            raise LedgerError(f"mode must be 'r' or 'a', not {mode!r}")
        size = ledger_size(p)
        if mode == "r" and not full_scan:
            found = read_indexed(p, size)
            if found is not None:
                index, ch, seal_ch = found
                return cls(p, index, (ch, seal_ch), Recovery(index.count, index_used=True))
        if mode == "r":
            scan = Scan(p).run()
            assert scan.ledger_ch is not None
            return cls(p, scan.index, (scan.ledger_ch, scan.seal_ch), scan.recovery, seals=scan.seals)
        f = locked(open(p, "r+b"), p)  # noqa: SIM115  # the writer keeps it open until close()
        try:
            scan = Scan(p).run()
            writer = resume(scan, f, fsync)
        except BaseException:
            f.close()
            raise
        assert scan.ledger_ch is not None
        return cls(p, scan.index, (scan.ledger_ch, scan.seal_ch), scan.recovery, writer, scan.seals)

    def head(self) -> Head:
        """Count of events and the hash of the last one."""
        return Head(self._index.count, self._index.head)

    def append(self, events: Sequence[PendingEvent], expected_head: str) -> LedgerBatch:
        """Seal ``events`` and write them as one flushed MCAP message if the head is ``expected_head``."""
        w = self._writer if not self._closed and self._writer is not None else self._writable()
        idx = self._index
        if expected_head != idx.head:
            raise HeadMismatch(expected_head, idx.head)
        sealed = seal_batch(events, idx.count, idx.head)
        if sealed:
            w.batch(idx.count, len(sealed), sealed[-1].hash, sealed[0].log_time, sealed.frame)
        return sealed

    def read(self, start: int = 0, stop: int | None = None) -> Iterator[Envelope]:
        """Envelopes with ``start <= seq < stop``, streamed in file order from the nearest indexed block."""
        end = check_range(start, stop, self._index.count)
        if start >= end:
            return iter(())
        return stream(self.path, self._index, self._ledger_ch, start, end)

    def put_snapshot(self, snapshot: Snapshot) -> None:
        """Write ``snapshot`` as one flushed message on the snapshot channel."""
        w = self._writable()
        v = snapshot.version
        head = self.head()
        if v == head.count:
            at: str | None = head.hash
        elif 0 < v < head.count:
            at = next(stream(self.path, self._index, self._ledger_ch, v - 1, v)).hash
        else:
            at = GENESIS_HASH if v == 0 else None
        check_snapshot(snapshot, head, at)
        w.snapshot(snapshot, encode_snapshot(snapshot))

    def snapshot_at_or_before(self, version: int) -> Snapshot | None:
        """The newest readable snapshot at or before ``version``; unreadable ones are skipped and reported."""
        idx = self._index
        i = bisect.bisect_right(idx.snap_versions, version)
        while i > 0:
            i -= 1
            snap = read_snapshot(self.path, idx, self._ledger_ch, idx.snap_offsets[i])
            if snap is not None and snap.version == idx.snap_versions[i]:
                return snap
            note = f"snapshot at byte {idx.snap_offsets[i]} (version {idx.snap_versions[i]}) unreadable"
            if note not in self.recovery.snapshots_ignored:
                self.recovery.snapshots_ignored.append(note)
        return None

    def snapshots(self) -> list[tuple[int, str]]:
        """(version, state_digest) of every indexed snapshot."""
        return list(zip(self._index.snap_versions, self._index.snap_digests))

    def put_seal(self, seal: Seal, key: str) -> None:
        """Write `seal` (made by public key `key`) as one flushed message on the seal channel."""
        w = self._writable()
        rec = seal_record(seal, key, self._index.count)
        w.seal(rec.seq, encode_seal(rec))
        assert self._seals is not None
        self._seals.append(rec)

    def seals(self) -> list[tuple[Seal, str]]:
        """(seal, key) of every seal in file order (a file without the seal channel has none)."""
        return as_seals(self._seal_records())

    def seal_keys(self) -> dict[str, int]:
        """How many seals each public key made."""
        return keys_of(self._seal_records())

    def _seal_records(self) -> list[SealRecord]:
        if self._seals is None:
            self._seals = read_seals(self.path, self._index, self._seal_ch)
        return self._seals

    def close(self) -> None:
        """Write the index and MCAP summary (when writing) and close the file."""
        if self._closed:
            return
        self._closed = True
        if self._writer is not None:
            self._writer.finish()

    def _writable(self) -> FileWriter:
        if self._closed:
            raise LedgerError(f"{self.path}: ledger store is closed")
        if self._writer is None:
            raise LedgerError(f"{self.path}: ledger opened read-only")
        return self._writer

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def open_ledger(path: str | os.PathLike[str], mode: Mode = "r", fsync: bool = False
                ) -> tuple[MCAPStore, Recovery]:
    """Open a ledger file after a full verifying scan; a damaged file yields its valid prefix and a report."""
    store = _guarded(MCAPStore._open, os.fspath(path), mode, fsync, True)
    return store, store.recovery


def _guarded(opener: Callable[[str, Mode, bool, bool], MCAPStore], p: str, mode: Mode, fsync: bool,
             full_scan: bool) -> MCAPStore:
    try:
        return opener(p, mode, fsync, full_scan)
    except OSError as e:
        raise LedgerError(f"{p}: cannot open ledger ({e.strerror or e})") from None
