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

`--secure` runs the same stream as a signed mission over mutual TLS under access control: a key directory is made
for the XL mission (24 robots) with `forestboard keys`' own code, the governor session listens on `tls/127.0.0.1`
with the access-control rules on its own session, each peer connects in client mode as robot rNN with its own
certificate, the keys are the project's (`fb/<m>/ledger`, acks on `fb/<m>/in/rNN/feedback`, tokens
`fb/<m>/alive/rNN`), every batch carries a seal (Ed25519 over seq and the batch's sha256, `ledger.trust`) and a peer
stamps a batch only after checking its hash and seal — so "reaches all peers" is commit to verified at every peer.
Without `--secure` the same keys are used over plain TCP with no seal; `--secure --no-seal` is TLS and access control
without seals (what the links cost, apart from the signatures). Printed in secure mode: "reaches all peers" (the
latest callback stamp) and "verified at all peers" (the latest stamp after the seal check).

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

import hashlib  # noqa: E402

import msgspec  # noqa: E402

from peers.bus.zenoh import ZenohBus, keyed_bus, zenoh_config  # noqa: E402

HEADER = 12  # seq (4 bytes) + publish monotonic_ns (8 bytes)
REC = HEADER + 16  # an ack record: the header, the callback's stamp, the stamp once the seal is checked
MISSION = "xl-42-ours"  # the key space of the XL mission (24 robots), whose keys --secure makes
SEAL_SEP = b"\n#seal#"


def robot(index: int) -> str:
    return f"r{index + 1:02d}"


def peer_main(index: int, endpoint: str, run: str, ack_every: int, keydir: str, seal: bool = True) -> None:
    """One peer process: ack ledger batches with (seq, publish stamp, receive stamp) records, `ack_every` batches
    per ack message (1 = an ack per batch). With a key directory: a TLS client as robot rNN that stamps a batch
    only once its seal is checked."""
    from ledger.trust import KeyDir, Seal, SealVerifier

    inbox: queue.SimpleQueue[tuple[bytes, int]] = queue.SimpleQueue()
    rid = robot(index)
    verifier: SealVerifier | None = None
    if keydir:
        bus = keyed_bus(keydir, rid, mode="client", connect=[endpoint], wait=30)
        verifier = KeyDir(keydir).verifier() if seal else None
    else:
        bus = ZenohBus(zenoh_config(mode="peer", connect=[endpoint]))
    seal_decoder = msgspec.json.Decoder(Seal)
    bus.subscribe(f"fb/{MISSION}/ledger", lambda _k, p: inbox.put((p, time.monotonic_ns())))
    bus.declare_alive(f"fb/{MISSION}/alive/{rid}")
    ack_key = f"fb/{MISSION}/in/{rid}/feedback"
    print("ready", flush=True)
    pending: list[bytes] = []
    while True:
        payload, received = inbox.get()
        head = payload[:HEADER]
        if verifier is not None:
            body, _, raw = payload.partition(SEAL_SEP)
            seal = seal_decoder.decode(raw)
            if seal.hash != hashlib.sha256(body).hexdigest() or verifier.check(seal) is not None:
                continue  # never stamped: the bench then reports the batch as not acked by all peers
        verified = time.monotonic_ns()
        pending.append(head + received.to_bytes(8, "big") + verified.to_bytes(8, "big"))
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


def _keys(tmp: str) -> str:
    """A key directory for the XL mission, made by `forestboard keys`' own code."""
    from forestboard.app.keydir import participants, write_keys

    parts = participants("xl", 42, [])
    d = Path(tmp) / "keys"
    write_keys(d, {"version": 1, "scenario": "xl", "seed": 42, "method": "ours", "mission": MISSION,
                   "participants": parts, "sources": [], "hosts": ["localhost", "127.0.0.1"],
                   "endpoint": "tls/127.0.0.1:7447"})
    return str(d)


def main(peers: int, batches: int, size: int, gap_ms: float, ack_every: int, secure: bool,
         seal: bool = True) -> None:
    import tempfile

    sys.path.insert(0, str(ROOT / "tests" / "bus"))
    from bus_support import free_endpoint, wait_for

    run = uuid.uuid4().hex[:8]
    tmp = tempfile.TemporaryDirectory(prefix="bench-bus-")
    keydir, signer = "", None
    endpoint = free_endpoint()
    if secure:
        from ledger.trust import KeyDir

        keydir = _keys(tmp.name)
        signer = KeyDir(keydir).signer() if seal else None
        endpoint = endpoint.replace("tcp/", "tls/")
        gov = keyed_bus(keydir, "governor", mode="peer", listen=[endpoint], connect=[])
    else:
        gov = ZenohBus(zenoh_config(mode="peer", listen=[endpoint]))
    acks: list[tuple[str, bytes, int]] = []
    lock = threading.Lock()

    def on_ack(key: str, payload: bytes) -> None:
        now = time.monotonic_ns()
        with lock:
            acks.append((key, payload, now))

    alive: set[str] = set()
    gov.subscribe(f"fb/{MISSION}/in/**", on_ack)
    gov.watch_alive(f"fb/{MISSION}/alive/*", lambda k, up: alive.add(k) if up else alive.discard(k))
    procs: list[subprocess.Popen[str]] = []
    try:
        t_spawn = time.monotonic()
        for i in range(peers):
            procs.append(subprocess.Popen(
                [sys.executable, __file__, "--peer", str(i), "--endpoint", endpoint, "--run", run,
                 "--ack-every", str(ack_every), "--keydir", keydir, *([] if seal else ["--no-seal"])],
                cwd=ROOT, stdout=subprocess.PIPE, text=True))
        for p in procs:
            assert p.stdout is not None
            ok, _, _ = select.select([p.stdout], [], [], 60)
            assert ok and p.stdout.readline().strip() == "ready", "a peer did not start"
        assert wait_for(lambda: len(alive) == peers, timeout=30), f"only {len(alive)} peers alive"
        # warm-up: publish until every peer's subscription is routed and its ack comes back
        ledger = f"fb/{MISSION}/ledger"

        def sealed(body: bytes, seq: int) -> bytes:
            if signer is None:
                return body
            seal = signer.sign(seq, hashlib.sha256(body).hexdigest())
            return body + SEAL_SEP + msgspec.json.encode(seal)

        warm = 0
        while True:
            gov.publish(ledger, sealed((0xFFFFFFFF - warm).to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big"),
                                       0xFFFFFFFF - warm))
            warm += 1
            time.sleep(0.01)
            with lock:
                if len({k for k, _, _ in acks}) == peers:
                    break
            assert time.monotonic() - t_spawn < 90, "peers never all acknowledged"
        print(f"{peers} peer processes up and routed in {time.monotonic() - t_spawn:.1f} s; "
              f"{batches} batches of {size} B, {gap_ms} ms apart, an ack per {ack_every} batch(es) per peer; "
              f"{('mutual TLS, access control, ' + ('signed and verified' if seal else 'no seals')) if secure else 'plain TCP, unsigned'}",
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
            gov.publish(ledger, sealed(seq.to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big") + pad, seq))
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
        tmp.cleanup()

    one_way: list[float] = []
    reach_all: dict[int, float] = {}
    rtt_all: dict[int, float] = {}
    per_batch: dict[int, int] = {}
    records = [(payload[o:o + REC], t_ack) for _k, payload, t_ack in got for o in range(0, len(payload), REC)]
    checked: dict[int, float] = {}
    for payload, t_ack in records:
        seq = int.from_bytes(payload[:4], "big")
        if seq >= batches:
            continue  # a late warm-up ack
        t_pub = int.from_bytes(payload[4:12], "big")
        t_recv = int.from_bytes(payload[12:20], "big")
        t_checked = int.from_bytes(payload[20:28], "big")
        checked[seq] = max(checked.get(seq, 0.0), (t_checked - t_pub) / 1e6)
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
    if secure and seal:
        print(_line("commit verified at all peers (ms)", [checked[s] for s in complete],
                    "target: median <= 2.5, p99 <= 10"))
    if ack_every == 1:  # with grouped acks the ack also waits for its group: no round trip to speak of
        print(_line("round trip to the last ack (ms)", [rtt_all[s] for s in complete]))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peers", type=int, default=24)
    ap.add_argument("--batches", type=int, default=500)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--gap-ms", type=float, default=2.0)
    ap.add_argument("--ack-every", type=int, default=1, help="batches per ack message from each peer")
    ap.add_argument("--secure", action="store_true", help="mutual TLS + access control + a seal on every batch")
    ap.add_argument("--no-seal", action="store_true", help="with --secure: TLS and access control, no seals")
    ap.add_argument("--keydir", default="", help=argparse.SUPPRESS)
    ap.add_argument("--peer", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--endpoint", default="", help=argparse.SUPPRESS)
    ap.add_argument("--run", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.peer is not None:
        peer_main(a.peer, a.endpoint, a.run, a.ack_every, a.keydir, not a.no_seal)
    else:
        print(f"cores: {os.cpu_count()}")
        main(a.peers, a.batches, a.size, a.gap_ms, a.ack_every, a.secure, not a.no_seal)
