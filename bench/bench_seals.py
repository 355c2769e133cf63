"""Benchmark: what sealing costs per batch, and what `replay --keys` adds to a replay.

1. Per batch, median of many calls (µs): the governor's Ed25519 signature over (seq, hash), its check against
   the trusted key, and `put_seal` on an MCAP ledger (one flushed message on the seal channel).
2. A factory mission run in-process twice, once plain and once sealed after every batch (the governor's rule):
   the head hashes must agree (seals never enter the chain), and the sealed file's size and seal count are shown.
3. `check_authorship` in-process on the sealed ledger (the chain walked with hashes recomputed, every seal checked).
4. `forestboard replay LEDGER`, whole command in a fresh process, median of the runs: the unsigned ledger, and the
   sealed one without a key and with `--keys DIR`; the difference is the cost of proving authorship (decoding
   and checking each seal once, and loading the signing library, ~50 ms of imports).

A script, not a test: on a shared machine read the medians, and compare trees in the same minutes.

    python bench/bench_seals.py [--scenario factory] [--seed 42] [--n 3000] [--runs 5] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ledger import GENESIS_HASH, LedgerBatch, MCAPStore, PendingEvent
from ledger.trust import KeyDir, Signer


def _median_us(fn: Callable[[int], object], n: int) -> float:
    times = []
    for i in range(n):
        t = time.perf_counter_ns()
        fn(i)
        times.append(time.perf_counter_ns() - t)
    return statistics.median(times) / 1000


def per_batch(n: int, tmp: Path) -> None:
    signer = Signer.generate()
    verifier = signer.verifier()
    hashes = [f"{i:064x}" for i in range(n)]
    seals = [signer.sign(i, h) for i, h in enumerate(hashes)]
    sign = _median_us(lambda i: signer.sign(i, hashes[i]), n)
    verify = _median_us(lambda i: verifier.check(seals[i]), n)
    assert all(verifier.check(s) is None for s in seals[:10])
    with MCAPStore.create(tmp / "put.mcap") as store:
        store.append([PendingEvent("e", b"{}", 0)], GENESIS_HASH)
        one = signer.sign(0, store.head().hash)
        put = _median_us(lambda i: store.put_seal(one, signer.public_key), n)
    print(f"per batch ({n} calls, median): sign {sign:.1f} µs, verify {verify:.1f} µs, "
          f"put_seal on MCAP {put:.1f} µs")


class _SealingMCAPStore(MCAPStore):
    """An MCAPStore that seals each batch right after writing it, as the governor does."""

    signer: Signer

    def append(self, events: Sequence[PendingEvent], expected_head: str) -> LedgerBatch:
        batch = super().append(events, expected_head)
        if batch:
            self.put_seal(self.signer.sign(batch[-1].seq, batch[-1].hash), self.signer.public_key)
        return batch


def missions(scenario: str, seed: int, tmp: Path) -> tuple[Path, Path, Path]:
    import forestboard.app.session as session

    signer = Signer.generate()
    keys = tmp / "keys"
    keys.mkdir()
    signer.save(keys / KeyDir.SIGNING_KEY)
    signer.verifier().save(keys / KeyDir.SIGNING_PUB)
    plain = session.run_mission(scenario, seed, "ours", ledger=tmp / "plain.mcap")
    _SealingMCAPStore.signer = signer
    session.MCAPStore = _SealingMCAPStore  # type: ignore[misc]
    try:
        sealed = session.run_mission(scenario, seed, "ours", ledger=tmp / "sealed.mcap")
    finally:
        session.MCAPStore = MCAPStore  # type: ignore[misc]
    with MCAPStore.open(sealed.ledger) as s:
        n_seals = len(s.seals())
    size_p, size_s = os.path.getsize(plain.ledger), os.path.getsize(sealed.ledger)
    print(f"{scenario} seed {seed}: {sealed.events} events, {n_seals} seals (one per batch); head "
          f"{sealed.head_hash[:16]} sealed, {plain.head_hash[:16]} plain, "
          f"{'equal' if plain.head_hash == sealed.head_hash else 'DIFFERENT'}")
    print(f"  file {size_p / 1e6:.2f} MB plain, {size_s / 1e6:.2f} MB sealed (+{(size_s - size_p) / 1e3:.1f} kB)")
    return Path(plain.ledger), Path(sealed.ledger), keys


def check_cost(ledger: Path, keys: Path, runs: int) -> None:
    from replay.authorship import check_authorship

    verifier = KeyDir(keys).verifier()
    walls = []
    for _ in range(runs):
        with MCAPStore.open(ledger) as store:
            t = time.perf_counter()
            got = check_authorship(store, verifier)
            walls.append(time.perf_counter() - t)
    assert got.proven, got.reason
    wall = statistics.median(walls)
    print(f"check_authorship in-process (open seals, walk the chain with hashes recomputed, check "
          f"{got.seals_checked} seals), median of {runs}: {wall * 1000:.1f} ms")


def replay_overhead(plain_ledger: Path, ledger: Path, keys: Path, runs: int) -> None:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")

    def whole(path: Path, *extra: str) -> float:
        walls = []
        for i in range(runs + 1):
            t = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "forestboard", "replay", str(path), *extra],
                                  capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())
            if done.returncode != 0:
                raise SystemExit(f"replay {' '.join(extra)} exited {done.returncode}: {done.stderr.strip()}")
            if i:
                walls.append(time.perf_counter() - t)
        return statistics.median(walls)

    unsigned = whole(plain_ledger)
    plain = whole(ledger)
    keyed = whole(ledger, "--keys", str(keys))
    print(f"replay, whole command, median of {runs}: unsigned ledger {unsigned:.3f} s; sealed ledger "
          f"{plain:.3f} s without a key, {keyed:.3f} s with --keys (+{(keyed - plain) * 1000:.0f} ms)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="factory")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--n", type=int, default=3000, help="calls per per-batch median")
    ap.add_argument("--runs", type=int, default=5, help="replay runs per median (after one warm-up)")
    ap.add_argument("--keep", metavar="DIR", help="write the ledgers and keys here (a new directory)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        tmp = Path(args.keep) if args.keep else Path(scratch)
        tmp.mkdir(parents=True, exist_ok=bool(not args.keep))
        per_batch(args.n, tmp)
        plain, ledger, keys = missions(args.scenario, args.seed, tmp)
        check_cost(ledger, keys, args.runs)
        replay_overhead(plain, ledger, keys, args.runs)


if __name__ == "__main__":
    main()
