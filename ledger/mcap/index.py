"""Where things are in a ledger file: seq blocks and snapshots -> byte offsets, the head, MCAP statistics.

A cold audit at version v must not scan the file: it needs the offset of the snapshot at or before v and of
the record holding seq v. Every batch that contains a multiple of ``BLOCK`` (and the first) gets an entry, so
a read starting anywhere streams at most about one block plus one batch before reaching its first event. The
writer keeps this in memory and stores it in one Metadata record at close; a scan rebuilds it. The batch after
each snapshot starts a block too, so an audit's tail read begins at the snapshot's version.
"""

from __future__ import annotations

import bisect

import msgspec

from ..envelope import GENESIS_HASH

BLOCK = 256


class IndexRecord(msgspec.Struct):
    """The index as stored in the file's ``forestboard.ledger_index`` Metadata record (JSON)."""

    count: int
    head_hash: str
    last_log_time: int
    blocks: list[tuple[int, int]]
    snapshots: list[tuple[int, int, str]]


class Index:
    """Where things are: seq blocks and snapshots -> byte offsets, and the head."""

    def __init__(self) -> None:
        self.count = 0
        self.head = GENESIS_HASH
        self.last_log_time = 0
        self.block_seqs: list[int] = []
        self.block_offsets: list[int] = []
        self.snap_versions: list[int] = []
        self.snap_offsets: list[int] = []
        self.snap_digests: list[str] = []
        self.data_end = 0
        self._block_next = True

    def add_batch(self, first: int, n: int, offset: int, head: str, log_time: int, end: int) -> None:
        """Record a batch of ``n`` events from seq ``first`` written at ``offset``..``end``."""
        if self._block_next or first % BLOCK == 0 or first // BLOCK != (first + n - 1) // BLOCK:
            self._block_next = False
            self.block_seqs.append(first)
            self.block_offsets.append(offset)
        self.count = first + n
        self.head = head
        self.last_log_time = log_time
        self.data_end = end

    def add_snapshot(self, version: int, offset: int, digest: str, end: int) -> None:
        """Record a snapshot message at ``offset``..``end``; a later one at the same version replaces it.

        The batch after a snapshot always starts a block, so a tail read from the snapshot starts right there.
        """
        self._block_next = True
        i = bisect.bisect_left(self.snap_versions, version)
        if i < len(self.snap_versions) and self.snap_versions[i] == version:
            self.snap_offsets[i], self.snap_digests[i] = offset, digest
        else:
            self.snap_versions.insert(i, version)
            self.snap_offsets.insert(i, offset)
            self.snap_digests.insert(i, digest)
        self.data_end = end

    def encode(self) -> str:
        """The JSON text stored in the index Metadata record."""
        rec = IndexRecord(self.count, self.head, self.last_log_time,
                           list(zip(self.block_seqs, self.block_offsets)),
                           list(zip(self.snap_versions, self.snap_offsets, self.snap_digests)))
        return msgspec.json.encode(rec).decode()

    @classmethod
    def decode(cls, text: str, data_end: int) -> Index:
        """The index back from its record at ``data_end``; ValueError/DecodeError if implausible."""
        rec = msgspec.json.decode(text, type=IndexRecord)
        idx = cls()
        idx.count, idx.head, idx.last_log_time = rec.count, rec.head_hash, rec.last_log_time
        idx.block_seqs = [s for s, _ in rec.blocks]
        idx.block_offsets = [o for _, o in rec.blocks]
        idx.snap_versions = [v for v, _, _ in rec.snapshots]
        idx.snap_offsets = [o for _, o, _ in rec.snapshots]
        idx.snap_digests = [d for _, _, d in rec.snapshots]
        idx.data_end = data_end
        if any(o >= data_end for o in idx.block_offsets + idx.snap_offsets):
            raise ValueError("index points past the data")
        if idx.count and not idx.block_seqs:
            raise ValueError("index has events but no blocks")
        return idx


class Stats:
    """What the MCAP summary's Statistics record counts, kept while writing or rebuilt by a scan."""

    def __init__(self) -> None:
        self.per_channel: dict[int, int] = {}
        self.messages = 0
        self.start_time = 0
        self.end_time = 0

    def add(self, channel: int, log_time: int) -> None:
        """Count one message."""
        if log_time < self.start_time or self.messages == 0:
            self.start_time = log_time
        self.end_time = max(self.end_time, log_time)
        counts = self.per_channel
        counts[channel] = counts.get(channel, 0) + 1
        self.messages += 1
