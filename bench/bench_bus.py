"""Commit-to-all-peers latency over the Zenoh bus on loopback: one publisher (the governor's role), N subscriber
PROCESSES (the peers), each acknowledging every batch on its own ack key.

Run: ``.venv/bin/python bench/bench_bus.py [--peers 24] [--batches 500] [--size 2048] [--gap-ms 2]``.

The governor session listens on a free `tcp/127.0.0.1` port; each peer process connects to it, subscribes to the
ledger key, declares a liveliness token and acknowledges every batch on `bench/<run>/ack/<peer>`. As in the
project, Zenoh callbacks only enqueue: the peer's main thread takes the sample from a queue and publishes the ack.
Batches carry their sequence number and are spaced `--gap-ms` apart (a paced stream, not a throughput test).

Clocks: `time.monotonic_ns()` is CLOCK_MONOTONIC, one clock for every process on this machine, so a peer stamps
the moment its callback saw a batch and that stamp minus the publish stamp is a true one-way latency (no /2
guess). Printed: one-way per (batch, peer); "reaches all peers" = per batch, the latest of the N one-way times —
the number the targets (median ≤ 2 ms, p99 ≤ 10 ms) are about; and the publisher-side round trip to the last ack,
for reference. Everything is in milliseconds.

`--ack-every K` makes each peer send one ack message per K batches (carrying the K receive stamps). With K = 1
(the default) the bench also carries N acks per batch, 12,000 ack messages per second at the defaults, and on a
2-core machine that load on 25 Python processes is what dominates the latency; with K = 25 (an ack per epoch-sized
group, as FACTS.md advises: "batch per epoch") the commit fan-out itself is measured.
"""

from __future__ import annotations

import argparse
import os
import queue
import select
import statistics
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from peers.bus_zenoh import ZenohBus, zenoh_config  # noqa: E402

HEADER = 12  # seq (4 bytes) + publish monotonic_ns (8 bytes)


def peer_main(index: int, endpoint: str, run: str, ack_every: int) -> None:
    """One peer process: ack ledger batches with (seq, publish stamp, receive stamp) records, `ack_every` batches
    per ack message (1 = an ack per batch)."""
    inbox: queue.SimpleQueue[tuple[bytes, int]] = queue.SimpleQueue()
    bus = ZenohBus(zenoh_config(mode="peer", connect=[endpoint]))
    bus.subscribe(f"bench/{run}/ledger", lambda _k, p: inbox.put((p[:HEADER], time.monotonic_ns())))
    bus.declare_alive(f"bench/{run}/alive/{index}")
    ack_key = f"bench/{run}/ack/{index}"
    print("ready", flush=True)
    pending: list[bytes] = []
    while True:
        head, received = inbox.get()
        pending.append(head + received.to_bytes(8, "big"))
        seq = int.from_bytes(head[:4], "big")
        if len(pending) >= ack_every or seq >= 0xFFFF0000 or seq % ack_every == ack_every - 1:
            bus.publish(ack_key, b"".join(pending))
            pending.clear()


def _pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def _line(name: str, xs: list[float], target: str = "") -> str:
    return (f"{name:<34} median {statistics.median(xs):7.3f}  p99 {_pct(xs, 0.99):7.3f}  max {max(xs):7.3f}"
            f"  (n={len(xs)}){'  ' + target if target else ''}")


def main(peers: int, batches: int, size: int, gap_ms: float, ack_every: int) -> None:
    sys.path.insert(0, str(ROOT / "tests" / "bus"))
    from bus_support import free_endpoint, wait_for

    run = uuid.uuid4().hex[:8]
    endpoint = free_endpoint()
    gov = ZenohBus(zenoh_config(mode="peer", listen=[endpoint]))
    acks: list[tuple[str, bytes, int]] = []
    lock = threading.Lock()

    def on_ack(key: str, payload: bytes) -> None:
        now = time.monotonic_ns()
        with lock:
            acks.append((key, payload, now))

    alive: set[str] = set()
    gov.subscribe(f"bench/{run}/ack/*", on_ack)
    gov.watch_alive(f"bench/{run}/alive/*", lambda k, up: alive.add(k) if up else alive.discard(k))
    procs: list[subprocess.Popen[str]] = []
    try:
        t_spawn = time.monotonic()
        for i in range(peers):
            procs.append(subprocess.Popen(
                [sys.executable, __file__, "--peer", str(i), "--endpoint", endpoint, "--run", run,
                 "--ack-every", str(ack_every)],
                cwd=ROOT, stdout=subprocess.PIPE, text=True))
        for p in procs:
            assert p.stdout is not None
            ok, _, _ = select.select([p.stdout], [], [], 60)
            assert ok and p.stdout.readline().strip() == "ready", "a peer did not start"
        assert wait_for(lambda: len(alive) == peers, timeout=30), f"only {len(alive)} peers alive"
        # warm-up: publish until every peer's subscription is routed and its ack comes back
        ledger = f"bench/{run}/ledger"
        warm = 0
        while True:
            gov.publish(ledger, (0xFFFFFFFF - warm).to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big"))
            warm += 1
            time.sleep(0.01)
            with lock:
                if len({k for k, _, _ in acks}) == peers:
                    break
            assert time.monotonic() - t_spawn < 90, "peers never all acknowledged"
        print(f"{peers} peer processes up and routed in {time.monotonic() - t_spawn:.1f} s; "
              f"{batches} batches of {size} B, {gap_ms} ms apart, an ack per {ack_every} batch(es) per peer",
              flush=True)
        time.sleep(0.2)
        with lock:
            acks.clear()

        pad = b"b" * max(0, size - HEADER)
        gap_ns = int(gap_ms * 1e6)
        next_at = time.monotonic_ns()
        for seq in range(batches):
            while (now := time.monotonic_ns()) < next_at:
                if next_at - now > 300_000:
                    time.sleep((next_at - now - 200_000) / 1e9)
            gov.publish(ledger, seq.to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big") + pad)
            next_at += gap_ns
        expected = peers * -(-batches // ack_every)
        wait_for(lambda: len(acks) >= expected, timeout=30)
        with lock:
            got = list(acks)
    finally:
        for p in procs:  # only the processes this bench spawned
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)
            if p.stdout is not None:
                p.stdout.close()
        gov.close()

    one_way: list[float] = []
    reach_all: dict[int, float] = {}
    rtt_all: dict[int, float] = {}
    per_batch: dict[int, int] = {}
    records = [(payload[o:o + 20], t_ack) for _k, payload, t_ack in got for o in range(0, len(payload), 20)]
    for payload, t_ack in records:
        seq = int.from_bytes(payload[:4], "big")
        if seq >= batches:
            continue  # a late warm-up ack
        t_pub = int.from_bytes(payload[4:12], "big")
        t_recv = int.from_bytes(payload[12:20], "big")
        ow = (t_recv - t_pub) / 1e6
        one_way.append(ow)
        reach_all[seq] = max(reach_all.get(seq, 0.0), ow)
        rtt_all[seq] = max(rtt_all.get(seq, 0.0), (t_ack - t_pub) / 1e6)
        per_batch[seq] = per_batch.get(seq, 0) + 1
    complete = [s for s, c in per_batch.items() if c == peers]
    print(f"acks received {len(one_way)} / {batches * peers}; batches acked by all peers {len(complete)} / {batches}")
    print(_line("one-way publish -> a peer (ms)", one_way))
    print(_line("commit reaches all peers (ms)", [reach_all[s] for s in complete],
                "target: median <= 2, p99 <= 10"))
    if ack_every == 1:  # with grouped acks the ack also waits for its group: no round trip to speak of
        print(_line("round trip to the last ack (ms)", [rtt_all[s] for s in complete]))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peers", type=int, default=24)
    ap.add_argument("--batches", type=int, default=500)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--gap-ms", type=float, default=2.0)
    ap.add_argument("--ack-every", type=int, default=1, help="batches per ack message from each peer")
    ap.add_argument("--peer", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", default="", help=argparse.SUPPRESS)
    ap.add_argument("--run", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.peer is not None:
        peer_main(a.peer, a.endpoint, a.run, a.ack_every)
    else:
        print(f"cores: {os.cpu_count()}")
        main(a.peers, a.batches, a.size, a.gap_ms, a.ack_every)
