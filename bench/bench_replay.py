"""Benchmark: cold audit of a 1,000,000-event ledger of real governor events — open the file, rebuild the state
at a random version from the newest trusted snapshot (every 1,000 events) plus a chain-checked fold of the tail.

The ledger is a synthetic mission (the tests' synthetic fixture: 200 nodes, 12 robots) driven to completion, then kept
running with epochs of robot feedback until it holds N events, written through the journal in batches of one
epoch. Prints the write rate, the full replay rate (chain check + fold of every event) and the median / p90 / max
cold audit latency over random versions. A script, not a test: run it on a quiet machine and read medians.

    python bench/bench_replay.py [--events 1000000] [--audits 30] [--dir DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

import synthetic  # bench/synthetic.py, shared with the tests
from governor.events import EpochEnded, EpochStarted, FeedbackRecorded
from governor.service.journal import Journal, ledger_schema
from ledger import MCAPStore
from replay.rebuild import rebuild


def write(path: str, n: int) -> float:
    t0 = time.perf_counter()
    with MCAPStore.create(path, batch_schema=ledger_schema()) as store:
        j = Journal(store, snapshot_every=1000)
        j.append([synthetic.declaration(nodes=200, robots=12, seed=1)], 0)
        batch: list = []
        for e in synthetic.drive(j.state, seed=1):
            batch.append(e)
            if isinstance(e, EpochEnded):
                j.append(batch, e.tick * 1000)
                batch = []
        if batch:
            j.append(batch, 0)
        epoch, tick = j.declared.clock.epoch, j.declared.clock.tick
        robots = sorted(j.declared.board.robots)
        while j.state.version < n:
            epoch += 1
            tick += 10
            evs = [EpochStarted(epoch=epoch, tick=tick)]
            evs += [FeedbackRecorded(epoch=epoch, robot=r, tick=tick, x=float(epoch % 50), y=1.0, energy=900.0)
                    for r in robots]
            evs.append(EpochEnded(epoch=epoch, tick=tick + 9))
            j.append(evs[: n - j.state.version], tick * 1000)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--events", type=int, default=1_000_000)
    ap.add_argument("--audits", type=int, default=30)
    ap.add_argument("--dir", default=None)
    args = ap.parse_args()
    d = args.dir or tempfile.mkdtemp(prefix="fb-replay-")
    path = os.path.join(d, "long.mcap")
    if not os.path.exists(path):
        secs = write(path, args.events)
        print(f"wrote {args.events} events in {secs:.1f} s ({args.events / secs:,.0f} events/s, journal fold + append)")
    size = os.path.getsize(path) / 1e6
    t0 = time.perf_counter()
    with MCAPStore.open(path, "r") as store:
        full = rebuild(store, use_snapshots=False)
    t_full = time.perf_counter() - t0
    print(f"ledger {size:.0f} MB; full replay (chain check + fold of every event) {t_full:.1f} s "
          f"= {full.version / t_full:,.0f} events/s; valid={full.valid}")
    rng = np.random.default_rng(7)
    lat = []
    for v in rng.integers(0, args.events + 1, args.audits):
        t0 = time.perf_counter()
        with MCAPStore.open(path, "r") as store:
            r = rebuild(store, int(v))
        lat.append((time.perf_counter() - t0) * 1000)
        assert r.valid and r.version == v
    lat.sort()
    print(f"cold audit at a random version ({args.audits} versions, snapshots every 1000): median "
          f"{statistics.median(lat):.1f} ms, p90 {lat[int(0.9 * len(lat)) - 1]:.1f} ms, max {lat[-1]:.1f} ms "
          f"(target <= 15 ms)")


if __name__ == "__main__":
    main()
