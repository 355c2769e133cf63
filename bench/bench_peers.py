"""Wall-clock, CPU time and peak resident memory of in-process missions (robot peers as threads over the
in-memory bus), optionally side by side with another checkout of the project.

Run: ``.venv/bin/python bench/bench_peers.py [--scenario medium] [--seed 42] [--method ours] [--repeat 3]
[--against OTHER_TREE]``, or ``.venv/bin/python bench/bench_peers.py --fold LEDGER.mcap`` for what a peer's reading of
a ledger costs (chain check and decoding, plus its own projection, or plus an `evolve` fold instead).

Each run is ``forestboard.app.session.run_mission(..., peers="inproc")`` in a fresh interpreter (so peak RSS is that
mission's alone), timed from just before the call to just after it returns: interpreter start-up and imports are
excluded, the audit at the end is included. With ``--against``, the runs alternate between the two trees (this
one, then the other, `repeat` times) so that machine load hits both alike; medians are printed, and whether the
head hashes agree (lockstep: they must)."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_CHILD = """
import json, resource, sys, time
from forestboard.app.session import run_mission
scenario, seed, method, ledger = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
t0, c0 = time.monotonic(), time.process_time()
r = run_mission(scenario, seed, method, peers="inproc", ledger=ledger)
wall, cpu = time.monotonic() - t0, time.process_time() - c0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "rss_mb": rss, "head_hash": r.head_hash, "events": r.events}))
"""


def run_once(tree: Path, scenario: str, seed: int, method: str, ledger: Path) -> dict[str, float | str]:
    """One mission in a fresh interpreter with `tree` first on the path."""
    done = subprocess.run([sys.executable, "-c", _CHILD, scenario, str(seed), method, str(ledger)], check=False,
                          capture_output=True, text=True, cwd=tree, env={"PYTHONPATH": str(tree)}, timeout=3600)
    if done.returncode != 0:
        raise SystemExit(f"{tree}: run failed ({done.returncode}): {done.stderr[-2000:]}")
    result: dict[str, float | str] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def fold_cost(path: Path, robots: int = 24) -> None:
    """CPU seconds a peer spends reading the ledger at `path`: chain+decode, + own projection, + evolve fold."""
    import time

    from governor.events import MissionDeclared
    from governor.fold.evolve import initial_state
    from governor.fold.ledger_fold import EnvelopeReader, LedgerFold
    from ledger import MCAPStore
    from peers.robot.robot import RobotPeer
    from sim2d import generate

    with MCAPStore.open(path, "r") as store:
        envs = list(store.read(0, store.head().count))

    def read() -> None:
        for _ in EnvelopeReader().events(envs):
            pass

    def project() -> None:
        peer: RobotPeer | None = None
        for env, event in EnvelopeReader().events(envs):
            if isinstance(event, MissionDeclared):
                peer = RobotPeer(event.robots[0].id, event, generate(event.scenario, event.seed))
            elif peer is not None:
                peer.on_event(event, env.seq)

    def fold() -> None:
        LedgerFold(initial_state()).run(envs)

    def best(fn: object) -> float:
        times = []
        for _ in range(3):
            t0 = time.process_time()
            fn()  # type: ignore[operator]
            times.append(time.process_time() - t0)
        return min(times)

    base, own, evolve = best(read), best(project), best(fold)
    n = len(envs)
    print(f"{path}: {n} events, best of 3, CPU seconds for one peer (x{robots} peers)")
    print(f"  chain check + decoding      {base:6.3f} s  {n / base:>9,.0f} events/s")
    print(f"  + own projection            {own:6.3f} s  projection alone {own - base:.3f} s (x{robots}: "
          f"{robots * (own - base):.1f} s)")
    print(f"  + evolve fold instead       {evolve:6.3f} s  evolve alone {evolve - base:.3f} s (x{robots}: "
          f"{robots * (evolve - base):.1f} s)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="medium")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--method", default="ours")
    ap.add_argument("--repeat", type=int, default=3, help="runs per tree (medians are printed)")
    ap.add_argument("--against", type=Path, default=None, help="another checkout to run alternately")
    ap.add_argument("--fold", type=Path, default=None, help="measure a peer's reading of this ledger instead")
    args = ap.parse_args()
    if args.fold is not None:
        fold_cost(args.fold)
        return 0
    trees = [ROOT] + ([args.against.resolve()] if args.against is not None else [])
    rows: dict[Path, list[dict[str, float | str]]] = {t: [] for t in trees}
    with tempfile.TemporaryDirectory(prefix="bench-peers-") as tmp:
        for k in range(args.repeat):
            for i, tree in enumerate(trees):
                rows[tree].append(run_once(tree, args.scenario, args.seed, args.method, Path(tmp) / f"{i}-{k}.mcap"))
    print(f"{args.scenario} seed {args.seed} method {args.method}, peers in-process, {args.repeat} run(s) per tree")
    for tree, rs in rows.items():
        med = {key: statistics.median(float(r[key]) for r in rs) for key in ("wall_s", "cpu_s", "rss_mb")}
        walls = " ".join(f"{float(r['wall_s']):.2f}" for r in rs)
        print(f"  {tree!s:<28} wall {med['wall_s']:7.2f} s ({walls})   cpu {med['cpu_s']:7.2f} s   "
              f"peak RSS {med['rss_mb']:7.0f} MB   events {rs[0]['events']}")
    heads = {str(r["head_hash"]) for rs in rows.values() for r in rs}
    print(f"  head hashes agree: {len(heads) == 1} ({min(heads)[:16]}...)")
    return 0 if len(heads) == 1 else 1


if __name__ == "__main__":
    raise SystemExit(main())
