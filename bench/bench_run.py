"""Wall time of one mission with its robot peers as OS processes over Zenoh against the same mission with peers
as threads over the in-memory bus (same scenario, seed, method; lockstep, so both write the same ledger).

Run: ``.venv/bin/python bench/bench_run.py [--scenario xl] [--seed 42] [--method ours] [--repeat 1]``.

Each run is the real CLI (`forestboard run SCENARIO --peers processes|inproc --json`) in a fresh process, so the
wall time includes interpreter start-up, the peers' start-up and join, every epoch's barrier and the audit.
Printed per mode: wall time, the governor's decision time (the cycle's wall-clock, physics and transport
excluded, from the run's summary), epochs and events; then the processes/inproc wall-time ratio and whether the
head hashes agree. Commit-to-all-peers latency is bench/bench_bus.py's job, not this one's."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_once(scenario: str, seed: int, method: str, peers: str, directory: Path, k: int) -> dict[str, object]:
    ledger = directory / f"{scenario}-{peers}-{k}.mcap"
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "forestboard", "run", scenario, "--seed", str(seed), "--method",
                           method, "--peers", peers, "--ledger", str(ledger), "--json", "--quiet"],
                          capture_output=True, text=True, cwd=ROOT, timeout=3600)
    wall = time.monotonic() - t0
    if done.returncode != 0:
        raise SystemExit(f"forestboard run --peers {peers} failed ({done.returncode}): {done.stderr[-2000:]}")
    summary = json.loads(done.stdout)
    return {"wall_s": wall, "decision_s": summary["metrics"]["decision_time_s"], "epochs": summary["metrics"]["epochs"],
            "events": summary["events"], "head_hash": summary["head_hash"], "processes": summary["processes"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="xl")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--method", default="ours")
    ap.add_argument("--repeat", type=int, default=1, help="runs per mode (medians are printed)")
    args = ap.parse_args()
    rows: dict[str, list[dict[str, object]]] = {"inproc": [], "processes": []}
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        for k in range(args.repeat):
            for peers in ("inproc", "processes"):
                rows[peers].append(run_once(args.scenario, args.seed, args.method, peers, Path(tmp), k))
    med = {p: {key: statistics.median(float(r[key]) for r in rs) for key in ("wall_s", "decision_s")}  # type: ignore[arg-type]
           for p, rs in rows.items()}
    print(f"{args.scenario} seed {args.seed} method {args.method}, {args.repeat} run(s) per mode, medians")
    for peers in ("inproc", "processes"):
        r = rows[peers][0]
        print(f"  {peers:<10} wall {med[peers]['wall_s']:8.2f} s   decision {med[peers]['decision_s']:7.3f} s   "
              f"epochs {r['epochs']}  events {r['events']}  OS processes {r['processes']}")
    print(f"  processes / inproc wall-time ratio: {med['processes']['wall_s'] / med['inproc']['wall_s']:.2f}")
    same = {str(r["head_hash"]) for rs in rows.values() for r in rs}
    print(f"  head hashes agree: {len(same) == 1}")
    return 0 if len(same) == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
