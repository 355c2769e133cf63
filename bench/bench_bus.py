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
group) the commit fan-out itself is measured.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import queue
import select
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import msgspec

from forestboard.app.session import free_port
from ledger.trust import KeyDir, Signer
from peers.bus.zenoh import ZenohBus, keyed_bus, zenoh_config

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
    from ledger.trust import Seal, SealVerifier

    inbox: queue.SimpleQueue[tuple[bytes, int]] = queue.SimpleQueue()
    rid = robot(index)
    verifier: SealVerifier | None = None
    if keydir:
        bus = keyed_bus(Path(keydir) / rid, rid, mode="client", connect=[endpoint], wait=30)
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


class Governor:
    """The publisher side: the governor's session, the peers alive and the acks it has collected (callbacks only
    record, under a condition the bench waits on), and the signer that seals each batch in secure mode."""

    def __init__(self, bus: ZenohBus, signer: Signer | None) -> None:
        self.bus, self.signer = bus, signer
        self.acks: list[tuple[str, bytes, int]] = []
        self.alive: set[str] = set()
        self.changed = threading.Condition()
        bus.subscribe(f"fb/{MISSION}/in/**", self._on_ack)
        bus.watch_alive(f"fb/{MISSION}/alive/*", self._on_alive)

    def _on_ack(self, key: str, payload: bytes) -> None:
        now = time.monotonic_ns()
        with self.changed:
            self.acks.append((key, payload, now))
            self.changed.notify_all()

    def _on_alive(self, key: str, up: bool) -> None:
        with self.changed:
            (self.alive.add if up else self.alive.discard)(key)
            self.changed.notify_all()

    def wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Whether `predicate` (read under the condition) holds within `timeout` seconds."""
        with self.changed:
            return self.changed.wait_for(predicate, timeout)

    def publish(self, seq: int, body: bytes) -> None:
        """Publish one batch on the ledger key, with its seal after `SEAL_SEP` when there is a signer."""
        if self.signer is not None:
            seal = self.signer.sign(seq, hashlib.sha256(body).hexdigest())
            body += SEAL_SEP + msgspec.json.encode(seal)
        self.bus.publish(f"fb/{MISSION}/ledger", body)

    def take_acks(self) -> list[tuple[str, bytes, int]]:
        """The acks collected so far; the list starts again empty."""
        with self.changed:
            got, self.acks = self.acks, []
        return got


def open_governor(tmp: str, secure: bool, seal: bool) -> tuple[Governor, str, str]:
    """The governor's session listening on a free loopback port: (governor, endpoint, key directory or "")."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    if not secure:
        return Governor(ZenohBus(zenoh_config(mode="peer", listen=[endpoint])), None), endpoint, ""
    keydir = _keys(tmp)
    endpoint = endpoint.replace("tcp/", "tls/")
    governor = Path(keydir) / "governor"
    bus = keyed_bus(governor, "governor", mode="peer", listen=[endpoint], connect=[])
    return Governor(bus, KeyDir(governor).signer() if seal else None), endpoint, keydir


def spawn_peers(peers: int, endpoint: str, run: str, ack_every: int, keydir: str,
                seal: bool) -> list[subprocess.Popen[str]]:
    """Start the peer processes and wait until each says it is ready."""
    procs = [subprocess.Popen(
        [sys.executable, __file__, "--peer", str(i), "--endpoint", endpoint, "--run", run,
         "--ack-every", str(ack_every), "--keydir", keydir, *([] if seal else ["--no-seal"])],
        stdout=subprocess.PIPE, text=True) for i in range(peers)]
    for p in procs:
        assert p.stdout is not None
        ok, _, _ = select.select([p.stdout], [], [], 60)
        assert ok and p.stdout.readline().strip() == "ready", "a peer did not start"
    return procs


def warm_up(gov: Governor, peers: int, deadline: float) -> None:
    """Publish warm-up batches until every peer's subscription is routed and its ack has come back."""
    assert gov.wait(lambda: len(gov.alive) == peers, timeout=30), f"only {len(gov.alive)} peers alive"
    warm = 0
    while not gov.wait(lambda: len({k for k, _, _ in gov.acks}) == peers, timeout=0.01):
        seq = 0xFFFFFFFF - warm
        gov.publish(seq, seq.to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big"))
        warm += 1
        assert time.monotonic() < deadline, "peers never all acknowledged"


def stream(gov: Governor, batches: int, size: int, gap_ms: float) -> None:
    """Publish `batches` batches of `size` bytes, `gap_ms` apart, each stamped with its seq and publish time."""
    pad = b"b" * max(0, size - HEADER)
    gap_ns = int(gap_ms * 1e6)
    next_at = time.monotonic_ns()
    for seq in range(batches):
        while (now := time.monotonic_ns()) < next_at:
            if next_at - now > 300_000:
                time.sleep((next_at - now - 200_000) / 1e9)
        gov.publish(seq, seq.to_bytes(4, "big") + time.monotonic_ns().to_bytes(8, "big") + pad)
        next_at += gap_ns


def stop(procs: list[subprocess.Popen[str]]) -> None:
    """Kill the peer processes this bench spawned and reap them."""
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=10)
        if p.stdout is not None:
            p.stdout.close()


def report(got: list[tuple[str, bytes, int]], batches: int, peers: int, verified: bool, ack_every: int) -> None:
    """Print the latencies the acks of the streamed batches carry (warm-up acks left out)."""
    one_way: list[float] = []
    reach_all: dict[int, float] = {}
    rtt_all: dict[int, float] = {}
    checked: dict[int, float] = {}
    per_batch: dict[int, int] = {}
    for _k, payload, t_ack in got:
        for o in range(0, len(payload), REC):
            seq, t_pub, t_recv, t_checked = (int.from_bytes(payload[o + a:o + b], "big")
                                             for a, b in ((0, 4), (4, 12), (12, 20), (20, 28)))
            if seq >= batches:
                continue  # a late warm-up ack
            ow = (t_recv - t_pub) / 1e6
            one_way.append(ow)
            reach_all[seq] = max(reach_all.get(seq, 0.0), ow)
            checked[seq] = max(checked.get(seq, 0.0), (t_checked - t_pub) / 1e6)
            rtt_all[seq] = max(rtt_all.get(seq, 0.0), (t_ack - t_pub) / 1e6)
            per_batch[seq] = per_batch.get(seq, 0) + 1
    complete = [s for s, c in per_batch.items() if c == peers]
    print(f"acks received {len(one_way)} / {batches * peers}; batches acked by all peers {len(complete)} / {batches}")
    print(_line("one-way publish -> a peer (ms)", one_way))
    print(_line("commit reaches all peers (ms)", [reach_all[s] for s in complete],
                "target: median <= 2, p99 <= 10"))
    if verified:
        print(_line("commit verified at all peers (ms)", [checked[s] for s in complete],
                    "target: median <= 2.5, p99 <= 10"))
    if ack_every == 1:  # with grouped acks the ack also waits for its group: no round trip to speak of
        print(_line("round trip to the last ack (ms)", [rtt_all[s] for s in complete]))


def main(peers: int, batches: int, size: int, gap_ms: float, ack_every: int, secure: bool,
         seal: bool = True) -> None:
    """Start the governor and the peers, warm the routes up, stream the batches and print the latencies."""
    tmp = tempfile.TemporaryDirectory(prefix="bench-bus-")
    gov, endpoint, keydir = open_governor(tmp.name, secure, seal)
    procs: list[subprocess.Popen[str]] = []
    try:
        t_spawn = time.monotonic()
        procs = spawn_peers(peers, endpoint, uuid.uuid4().hex[:8], ack_every, keydir, seal)
        warm_up(gov, peers, deadline=t_spawn + 90)
        links = ("mutual TLS, access control, " + ("signed and verified" if seal else "no seals")
                 if secure else "plain TCP, unsigned")
        print(f"{peers} peer processes up and routed in {time.monotonic() - t_spawn:.1f} s; "
              f"{batches} batches of {size} B, {gap_ms} ms apart, an ack per {ack_every} batch(es) per peer; "
              f"{links}", flush=True)
        time.sleep(0.2)
        gov.take_acks()
        stream(gov, batches, size, gap_ms)
        expected = peers * -(-batches // ack_every)
        gov.wait(lambda: len(gov.acks) >= expected, timeout=30)
        got = gov.take_acks()
    finally:
        stop(procs)
        gov.bus.close()
        tmp.cleanup()
    report(got, batches, peers, secure and seal, ack_every)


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
