"""What a what-if costs: the time to fork a mission at its middle epoch against the wall-clock of the original run,
measured side by side (run, fork, run, fork, ...: the fork re-simulates its prefix, so it costs about a run), and
`compare` on two XL ledgers; with `--xl`, the XL checks the unit tests leave out for their time: forks at the
first, middle and last epoch of the XL mission reproduce the prefix byte for byte (read back and compared here,
independently of the fork's own check), and the middle one without a change has the original's commitments in
every epoch and identical audited metrics.

Run: ``.venv/bin/python bench/bench_fork.py [--scenarios medium,large] [--rounds 3] [--xl]``.

Every run and fork is in-process (`run_mission` / `fork_mission`, peers as threads, lockstep), in this process,
so interpreter start-up is not in either number; each wall-clock includes the audit that both do at the end.
Printed: per scenario the medians (and every round) of run and fork wall time and their ratio; the compare time
(median of `--rounds` calls of `forestboard.app.comparing.compare_files`, both ledgers read and audited each
time); and for --xl one line per fork with the prefix verdict."""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import msgspec

from forestboard.app.comparing import compare_files
from forestboard.app.fork import fork_mission
from forestboard.app.session import run_mission
from ledger import MCAPStore


def _epochs(path: Path) -> list[tuple[int, int]]:
    """(epoch, seq of its epoch-started) of a ledger."""
    with MCAPStore.open(path, "r") as store:
        return [(msgspec.json.decode(e.payload)["epoch"], e.seq) for e in store.read() if e.kind == "epoch-started"]


def _prefix_equal(original: Path, fork: Path, n: int) -> bool:
    with MCAPStore.open(original, "r") as a, MCAPStore.open(fork, "r") as b:
        want = [(e.kind, bytes(e.payload), e.log_time, e.hash) for e in a.read(0, n)]
        got = [(e.kind, bytes(e.payload), e.log_time, e.hash) for e in b.read(0, n)]
        forked = next(iter(b.read(n, n + 1)))
    return got == want and forked.kind == "forked"


def timed_pair(scenario: str, rounds: int, tmp: Path) -> dict[str, object]:
    """Alternate a run of `scenario` (seed 42, ours) and a fork of the first run at its middle epoch."""
    runs: list[float] = []
    forks: list[float] = []
    original = tmp / f"{scenario}-0.mcap"
    for k in range(rounds):
        path = original if k == 0 else tmp / f"{scenario}-{k}.mcap"
        t0 = time.perf_counter()
        run_mission(scenario, 42, "ours", peers="inproc", ledger=path)
        runs.append(time.perf_counter() - t0)
        epochs = _epochs(original)
        middle = epochs[len(epochs) // 2][0]
        t0 = time.perf_counter()
        fork_mission(str(original), middle, tmp / f"{scenario}-fork-{k}.mcap")
        forks.append(time.perf_counter() - t0)
    return {"scenario": scenario, "epochs": len(_epochs(original)), "middle": middle, "runs": runs, "forks": forks,
            "ratio": statistics.median(forks) / statistics.median(runs)}


def xl_checks(rounds: int, tmp: Path) -> None:
    """Forks of the XL mission at its first, middle and last epoch, checked; compare timed on two XL ledgers."""
    original = tmp / "xl.mcap"
    t0 = time.perf_counter()
    run_mission("xl", 42, "ours", peers="inproc", ledger=original)
    print(f"xl run          {time.perf_counter() - t0:7.1f} s")
    epochs = _epochs(original)
    seqs = dict(epochs)
    middle = epochs[len(epochs) // 2][0]
    for epoch in (1, middle, epochs[-1][0]):
        out = tmp / f"xl-fork-{epoch}.mcap"
        t0 = time.perf_counter()
        fork_mission(str(original), epoch, out)
        wall = time.perf_counter() - t0
        ok = _prefix_equal(original, out, seqs[epoch])
        print(f"xl fork e{epoch:<5}  {wall:7.1f} s  prefix of {seqs[epoch]} events "
              f"{'equal byte for byte' if ok else 'DIFFERS'}")
    same = compare_files(str(original), str(tmp / f"xl-fork-{middle}.mcap"))
    print(f"xl fork e{middle} without a change: {same['commitments']['only_a']} commitments only in the original, "
          f"{same['commitments']['only_b']} only in the fork, identical audited metrics: {same['identical_metrics']}")
    other = tmp / "xl-global-repair-fork.mcap"
    fork_mission(str(original), middle, other, method="global-repair")
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        cmp = compare_files(str(original), str(other))
        times.append(time.perf_counter() - t0)
    listed = ", ".join(f"{t:.2f}" for t in times)
    print(f"compare xl      median {statistics.median(times):.2f} s over {rounds} ({listed}); "
          f"{cmp['events']['a']} + {cmp['events']['b']} events, {cmp['epochs_differing']} epochs differ")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="medium,large")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--xl", action="store_true", help="the XL forks and the compare of two XL ledgers")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="fb-fork-") as d:
        tmp = Path(d)
        for scenario in [s for s in args.scenarios.split(",") if s]:
            r = timed_pair(scenario, args.rounds, tmp)
            runs, forks = r["runs"], r["forks"]
            assert isinstance(runs, list) and isinstance(forks, list)
            print(f"{scenario:<8} {r['epochs']} epochs, fork at {r['middle']}: run median "
                  f"{statistics.median(runs):.1f} s ({', '.join(f'{t:.1f}' for t in runs)}), fork median "
                  f"{statistics.median(forks):.1f} s ({', '.join(f'{t:.1f}' for t in forks)}), fork / run "
                  f"{r['ratio']:.2f}", flush=True)
        if args.xl:
            xl_checks(args.rounds, tmp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
