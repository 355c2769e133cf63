"""Does the risk term matter? `ours` (β from the declaration) against `no-risk-cost` (β = 0) on a few seeds.

Run: ``.venv/bin/python bench/bench_risk.py [--scenario medium] [--seeds 42 43 44 45 46] [--json]``.

Each run is the real CLI (`forestboard run SCENARIO --peers inproc --json`) in a fresh process, lockstep, so a row
is reproducible. Printed per run and as a mean per method: safe completion, invalid commitments (and the
unforeseeable share), decision epochs, the energy the fleet drew (Σ over robots of declared capacity minus the
energy of its last recorded feedback, read from the ledger) and the ledger's size on disk."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from ledger import open_ledger
from governor.state.state import State
from replay.rebuild import rebuild

ROOT = Path(__file__).resolve().parent.parent

METHODS = ("ours", "no-risk-cost")
COLUMNS = ("safe_completion", "invalid", "invalid_unforeseeable", "epochs", "energy_j", "ledger_mb")


def energy_drawn(ledger: Path) -> float:
    """Σ (capacity − last reported energy) over the declared robots."""
    store, _ = open_ledger(ledger)
    try:
        state = rebuild(store).state
    finally:
        store.close()
    assert isinstance(state, State), "the ledger declares no mission"
    return sum(r.capacity - r.energy for r in state.board.robots.values())


def run_once(scenario: str, seed: int, method: str, directory: Path) -> dict[str, Any]:
    ledger = directory / f"{scenario}-{seed}-{method}.mcap"
    done = subprocess.run([sys.executable, "-m", "forestboard", "run", scenario, "--seed", str(seed), "--method",
                           method, "--peers", "inproc", "--ledger", str(ledger), "--json", "--quiet"],
                          capture_output=True, text=True, cwd=ROOT, timeout=3600)
    if done.returncode != 0:
        raise SystemExit(f"forestboard run {scenario} {seed} {method} failed: {done.stderr[-2000:]}")
    m = json.loads(done.stdout)["metrics"]
    return {"scenario": scenario, "seed": seed, "method": method, "safe_completion": m["safe_completion"],
            "invalid": m["invalid"], "invalid_unforeseeable": m["invalid_unforeseeable"], "epochs": m["epochs"],
            "energy_j": energy_drawn(ledger), "ledger_mb": ledger.stat().st_size / 1e6}


def _fmt(v: Any) -> str:
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="medium", help="scenario name (default medium)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[42, 43, 44, 45, 46], help="seeds (default 42-46)")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON list")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench-risk-") as tmp:
        for seed in args.seeds:
            for method in METHODS:
                rows.append(run_once(args.scenario, seed, method, Path(tmp)))
                if not args.json:
                    print("  ".join(f"{k}={_fmt(rows[-1][k])}" for k in ("seed", "method", *COLUMNS)), flush=True)
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"\nmean over seeds {args.seeds} ({args.scenario}):")
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        print(f"  {method:13s} " + "  ".join(f"{k}={statistics.fmean(r[k] for r in mine):.3f}" for k in COLUMNS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
