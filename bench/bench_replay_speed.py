"""Benchmark: domain replay of one ledger file — what `forestboard replay LEDGER --no-snapshots` does after start-up:
the chain-checked read of every envelope, the typed decode of every event and the fold with `evolve`, ending in
the state digest.

Each run opens the file (footer, summary and index only) and rebuilds the head state without snapshots; the first
run is a warm-up that is not counted. Prints the median wall-clock and process CPU time over the runs, events/s
for both, and the head hash and state digest, so two trees can be compared on the same file (the digests must
agree). A script, not a test: on a shared machine compare trees in the same minutes and read the CPU column.

    python bench/bench_replay_speed.py LEDGER.mcap [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from ledger import MCAPStore
from replay.rebuild import rebuild


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ledger")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    walls: list[float] = []
    cpus: list[float] = []
    for i in range(args.runs + 1):
        with MCAPStore.open(args.ledger, "r") as store:
            w, c = time.perf_counter(), time.process_time()
            result = rebuild(store, use_snapshots=False)
            if i:
                walls.append(time.perf_counter() - w)
                cpus.append(time.process_time() - c)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    n = result.version
    print(f"{args.ledger}: {n} events, valid={result.valid}")
    print(f"  wall median {wall:.3f} s = {n / wall / 1000:.1f}k events/s; "
          f"cpu median {cpu:.3f} s = {n / cpu / 1000:.1f}k events/s ({args.runs} runs)")
    print(f"  head {result.head_hash[:16]}  state digest {result.state_digest[:16]}")


if __name__ == "__main__":
    main()
