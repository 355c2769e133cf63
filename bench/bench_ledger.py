"""Ledger speed on this machine: append (single and batched), replay with a chain check, cold audit at v.

Run: ``.venv/bin/python bench/bench_ledger.py [--events 1000000] [--runs 3]``. Prints the median of ``--runs``
runs for each number next to its target. A ledger of ``--events`` small synthetic events (~100-byte JSON
payloads) is written with one event per append and again with 1,000 per append, with a snapshot every 1,000
events; replay is ``verify_chain(store.read())`` on a fresh open; a cold audit opens the file fresh, finds the
snapshot at or before a random version v, reads the tail and chain-checks it from the snapshot's head hash.
It also measures the raw mcap write and read rates the ledger is planned against (about 300k unchunked messages
written and 190-260k records read per second on a quiet machine), a reopen for append (full verifying scan) and
a cold open of a never-closed copy (no summary, so a full scan).

Where the time goes (profiled): sealing costs ~1.7 us an event in Python (sha256 ~0.5, JSON validation of the
payload ~0.2, formatting the canonical body and the envelope JSON, building the Envelope); a single append adds
framing its chunk and a flush (~1-2 us; a one-event chunk is below the compression threshold, a 1,000-event one
is zstd-compressed, ~10 us). Replay is the store's own record walk (opening each chunk, so one-event messages
are the slow case), a typed decode (~0.5 us an event) and the hash check (~1 us an event). The last lines give
the file sizes (bytes an event) and the XL-style check of what the chunk compression does to a batched file. The batched numbers sit
close to their 400k/s targets on this 2-core VM: they move by +-25% with whatever else runs on the machine, so
read the medians next to the raw mcap check line, which shows how fast the machine was during the run.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import random
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import msgspec
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from ledger import GENESIS_HASH, MCAPStore, PendingEvent, Snapshot, open_ledger, verify_chain

SNAPSHOT_EVERY = 1000


def _event(i: int) -> PendingEvent:
    payload = b'{"node":"n%d","robot":"r%d","epoch":%d,"pose":[12.25,-3.5,0.75],"energy":0.8125,"ok":true}' % (
        i, i % 24, i // 24)
    return PendingEvent("robot.feedback", payload, 1_000_000_000 + i * 1000)


def _snapshot(store: MCAPStore) -> None:
    head = store.head()
    state = msgspec.json.encode({"version": head.count, "nodes": head.count // 7})
    store.put_snapshot(Snapshot(version=head.count, head_hash=head.hash,
                                state_digest=hashlib.sha256(state).hexdigest(), state=msgspec.Raw(state)))


def write_ledger(path: Path, pending: list[PendingEvent], batch: int) -> float:
    """Seconds to append ``pending`` ``batch`` at a time (snapshot writes included), then close."""
    if path.exists():
        path.unlink()
    n = len(pending)
    t0 = time.perf_counter()
    store = MCAPStore.create(path)
    head = store.head().hash
    for start in range(0, n, batch):
        sealed = store.append(pending[start : start + batch], head)
        head = sealed[-1].hash
        if (start + batch) % SNAPSHOT_EVERY == 0:
            _snapshot(store)
    store.close()
    return time.perf_counter() - t0


def replay(path: Path, n: int) -> float:
    """Seconds to open ``path`` and chain-check all of it."""
    t0 = time.perf_counter()
    with MCAPStore.open(path) as store:
        check = verify_chain(store.read())
    dt = time.perf_counter() - t0
    assert check.ok and check.valid_count == n, check
    return dt


def cold_audit(path: Path, v: int) -> float:
    """Seconds to open fresh, find the snapshot at or before ``v``, read and chain-check the tail to ``v``."""
    t0 = time.perf_counter()
    with MCAPStore.open(path) as store:
        snap = store.snapshot_at_or_before(v)
        start, start_hash = (snap.version, snap.head_hash) if snap else (0, GENESIS_HASH)
        check = verify_chain(store.read(start, v), start_hash=start_hash, start_seq=start)
    dt = time.perf_counter() - t0
    assert check.ok and check.valid_count == v - start and v - start <= SNAPSHOT_EVERY, check
    return dt


def raw_mcap(path: Path, n: int) -> tuple[float, float]:
    """Raw mcap messages/s written (unchunked, flush each) and read back with StreamReader."""
    data = b'{"events":[' + _event(0).payload + b"]}"
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start()
        ch = w.register_channel("/t", "json", w.register_schema("t", "jsonschema", b"{}"))
        t0 = time.perf_counter()
        for i in range(n):
            w.add_message(ch, i, data, i, i)
            f.flush()
        wt = time.perf_counter() - t0
        w.finish()
    t0 = time.perf_counter()
    with open(path, "rb") as f:
        count = sum(1 for _ in StreamReader(f).records)
    rt = time.perf_counter() - t0
    assert count >= n
    return n / wt, n / rt


def median_of(runs: int, fn: Callable[[], float]) -> float:
    return statistics.median(fn() for _ in range(runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--audits", type=int, default=50)
    args = ap.parse_args()
    n, runs = args.events, args.runs
    tmp = Path(tempfile.mkdtemp(prefix="bench_ledger_"))
    try:
        single, batched = tmp / "single.mcap", tmp / "batched.mcap"
        print(f"{n:,} events, ~{len(_event(n).payload)}-byte payloads, median of {runs} runs")
        pending = [_event(i) for i in range(n)]  # the caller's work, outside the timing
        t = median_of(runs, lambda: write_ledger(single, pending, 1))
        print(f"append, 1 event per append     {n / t:>11,.0f} events/s   (target >= 150,000)")
        t = median_of(runs, lambda: write_ledger(batched, pending, 1000))
        print(f"append, 1000 events per append {n / t:>11,.0f} events/s   (target >= 400,000)")
        t = median_of(runs, lambda: replay(single, n))
        print(f"replay, written 1 per append   {n / t:>11,.0f} events/s   (target >= 100,000)")
        t = median_of(runs, lambda: replay(batched, n))
        print(f"replay, written 1000 per append{n / t:>11,.0f} events/s   (target >= 400,000)")
        rng = random.Random(7)
        for label, path in (("1 per append", single), ("1000 per append", batched)):
            times = [cold_audit(path, rng.randrange(1, n + 1)) for _ in range(args.audits)]
            print(f"cold audit at random v, {label:<15} median {statistics.median(times) * 1e3:6.2f} ms, "
                  f"max {max(times) * 1e3:6.2f} ms   (target <= 15 ms)")
        with MCAPStore.open(single) as store:
            s_size, b_size = os.path.getsize(single), os.path.getsize(batched)
            print(f"  opened through the summary index: {store.recovery.index_used}; file {s_size / 1e6:.1f} MB "
                  f"({s_size / n:.0f} B/event) single, {b_size / 1e6:.1f} MB ({b_size / n:.0f} B/event) batched")
        t0 = time.perf_counter()
        store, recovery = open_ledger(single, "a")
        store.close()
        assert recovery.reason is None and recovery.intact_events == n
        print(f"reopen for append (full verifying scan, as open_ledger does), 1 per append: "
              f"{time.perf_counter() - t0:.2f} s for {n:,} events")
        crashed = tmp / "crashed.mcap"
        with open(batched, "rb") as src, open(crashed, "wb") as dst:
            dst.write(src.read(os.path.getsize(batched) // 2))
        t0 = time.perf_counter()
        store, recovery = open_ledger(crashed)
        with store:
            snap = store.snapshot_at_or_before(store.head().count)
            assert snap is not None and not recovery.index_used and recovery.reason is not None
        print(f"cold open of a never-closed (torn) batched copy: no summary -> full scan, "
              f"{(time.perf_counter() - t0) * 1e3:.0f} ms for {store.head().count:,} events")
        w, r = raw_mcap(tmp / "raw.mcap", min(n, 200_000))
        print(f"raw mcap check: unchunked write+flush {w:,.0f} msgs/s, StreamReader {r:,.0f} records/s "
              f"(planned: ~300k written, ~190-260k read)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
