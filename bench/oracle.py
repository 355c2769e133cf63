"""The behaviour oracle: re-run a fixed set of missions and compare their ledger heads with the recorded ones.

A refactor of the core must not change a single ledger byte. Lockstep missions are deterministic (docs/design.md
rule 7), so the head hash of a ledger is a one-line fingerprint of everything the governor decided; the audited
metrics (decision time left out) fingerprint the independent auditor the same way. The fixed set is
factory 42–46 × every method, medium 42–46 × every method, large 42–51 `ours` and xl 42 `ours`.

    .venv/bin/python bench/oracle.py                 # re-run everything, compare with bench/oracle_heads.json
    .venv/bin/python bench/oracle.py --only factory  # a subset (scenario name, or scenario:seed:method)
    .venv/bin/python bench/oracle.py --quick         # 17 runs (~2 min): factory 42 × every method, medium 42
                                                     # ours / global-repair / noisy-agent, large 42 ours
    .venv/bin/python bench/oracle.py --record        # write the file anew (only after an intended change)

Exit 0 when every run matches, 1 when any differs (each difference is printed), 2 on bad input. An intended
change of behaviour is its own commit that re-records the file and names the runs whose heads changed."""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

HEADS = Path(__file__).with_name("oracle_heads.json")


def runs() -> list[tuple[str, int, str]]:
    """The fixed set of (scenario, seed, method) the oracle covers, in a stable order."""
    from forestboard.app.methods import METHODS

    out = [(s, seed, m) for s in ("factory", "medium") for seed in range(42, 47) for m in sorted(METHODS)]
    out += [("large", seed, "ours") for seed in range(42, 52)]
    out.append(("xl", 42, "ours"))
    return out


def key(run: tuple[str, int, str]) -> str:
    return f"{run[0]}:{run[1]}:{run[2]}"


def fingerprint(run: tuple[str, int, str]) -> dict[str, object]:
    """Run one mission in-process and return what the oracle compares."""
    import msgspec

    from forestboard.runtime import tune_gc
    from forestboard.app.session import run_mission

    tune_gc()
    scenario, seed, meth = run
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="oracle-") as tmp:
        res = run_mission(scenario, seed, meth, ledger=Path(tmp) / "ledger.mcap")
    metrics = msgspec.structs.replace(res.metrics, decision_time_s=None)
    audit = hashlib.sha256(msgspec.json.Encoder(order="deterministic").encode(metrics)).hexdigest()
    return {"run": key(run), "head_hash": res.head_hash, "events": res.events, "state_digest": res.state_digest,
            "audit_digest": audit, "wall_s": round(time.monotonic() - t0, 2)}


QUICK = ("factory:42:*", "medium:42:ours", "medium:42:global-repair", "medium:42:noisy-agent", "large:42:ours")


def select(all_runs: list[tuple[str, int, str]], only: list[str]) -> list[tuple[str, int, str]]:
    """The runs named by `only`: a scenario name, a scenario:seed:method key, or scenario:seed:* (all methods)."""
    if not only:
        return all_runs
    chosen = [r for r in all_runs
              if any(o == r[0] or o == key(r) or o == f"{r[0]}:{r[1]}:*" for o in only)]
    if not chosen:
        raise SystemExit(f"oracle: --only {' '.join(only)} matches no run (e.g. factory, medium:42:ours)")
    return chosen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help=f"write {HEADS.name} anew from this tree")
    ap.add_argument("--only", nargs="*", default=[], help="scenario names or scenario:seed:method keys")
    ap.add_argument("--quick", action="store_true", help="only the quick subset (" + " ".join(QUICK) + ")")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    args = ap.parse_args()
    if args.jobs < 1:
        print("oracle: --jobs must be at least 1", file=sys.stderr)
        return 2
    if args.record and (args.only or args.quick):
        print("oracle: --record re-records every run; it takes no --only or --quick", file=sys.stderr)
        return 2
    todo = select(runs(), list(QUICK) + args.only if args.quick else args.only)
    recorded: dict[str, dict[str, object]] = {}
    if not args.record:
        if not HEADS.exists():
            print(f"oracle: {HEADS.name} is missing; record it first with --record", file=sys.stderr)
            return 2
        recorded = json.loads(HEADS.read_text())["runs"]
    results: dict[str, dict[str, object]] = {}
    bad = 0
    t0 = time.monotonic()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.jobs, maxtasksperchild=4) as pool:
        for i, fp in enumerate(pool.imap_unordered(fingerprint, todo), 1):
            results[str(fp["run"])] = fp
            status = "recorded"
            if not args.record:
                want = recorded.get(str(fp["run"]))
                same = want is not None and all(want[k] == fp[k] for k in ("head_hash", "events", "audit_digest"))
                status = "same" if same else "DIFFERS"
                if not same:
                    bad += 1
                    print(f"  {fp['run']}: recorded {want} now {fp}", flush=True)
            print(f"[{i}/{len(todo)}] {fp['run']:<32} {str(fp['head_hash'])[:16]} {fp['events']:>6} events "
                  f"{fp['wall_s']:>6.1f} s  {status}", flush=True)
    if args.record:
        ordered = {key(r): {k: v for k, v in results[key(r)].items() if k not in ("run", "wall_s")} for r in todo}
        HEADS.write_text(json.dumps({"about": "head hashes of the oracle runs (bench/oracle.py)", "runs": ordered},
                                    indent=1) + "\n")
        print(f"recorded {len(ordered)} runs in {HEADS} ({time.monotonic() - t0:.0f} s)")
        return 0
    print(f"{len(todo) - bad}/{len(todo)} runs identical to the record ({time.monotonic() - t0:.0f} s)")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
