"""What the verifier stops: the noisy agent's proposals per kind of mistake, and the same agent without the gate.

For each (scenario, seed) it runs `noisy-agent` (ours + the noisy proposer, every proposal through Ω) and
`noisy-agent-unverified` (the same proposals, no gate) in lockstep, and prints per kind: proposed, rejected by the
predicate the kind aims at, committed; then, for both methods, invalid commitments, lock violations and safe
completion as the auditor reports them. With --baselines it prints the four baselines' lock violations, invalid
commitments and safe completion on factory 42–46 instead.

    .venv/bin/python bench/bench_noisy.py                      # medium 42
    .venv/bin/python bench/bench_noisy.py --runs medium:42 large:42
    .venv/bin/python bench/bench_noisy.py --baselines"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path


def run(scenario: str, seed: int, method: str, tmp: str) -> tuple[object, str]:
    from forestboard.app.session import run_mission

    path = Path(tmp) / f"{scenario}-{seed}-{method}.mcap"
    res = run_mission(scenario, seed, method, ledger=path)
    return res.metrics, str(path)


def summary(m: object) -> str:
    return (f"invalid {m.invalid:4d}  lock {m.lock_violations:4d}  dup {m.duplicates:3d}  "  # type: ignore[attr-defined]
            f"safe {m.safe_completion:.3f}  raw {m.raw_completion:.3f}  commits {m.commitments}")  # type: ignore[attr-defined]


def noisy(scenario: str, seed: int) -> None:
    from forestboard.evaluation.noisy_kinds import KINDS, ledger_kinds

    with tempfile.TemporaryDirectory(prefix="bench-noisy-") as tmp:
        m, ledger = run(scenario, seed, "noisy-agent", tmp)
        counts = ledger_kinds(ledger)
        mu, _ = run(scenario, seed, "noisy-agent-unverified", tmp)
    print(f"{scenario} {seed}: noisy agent, per kind (proposed / rejected by its target predicate / committed)")
    for kind in KINDS:
        p, r, c = (counts[kind][k] for k in ("proposed", "rejected", "committed"))
        print(f"  {kind:6s} {p:5d} {r:5d} {c:5d}")
    print(f"  noisy-agent             {summary(m)}")
    print(f"  noisy-agent-unverified  {summary(mu)}")


def baselines() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-noisy-") as tmp:
        for meth in ("dart-dag", "lip-lp", "greedy", "random"):
            for seed in range(42, 47):
                m, _ = run("factory", seed, meth, tmp)
                print(f"factory {seed} {meth:9s} {summary(m)}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="*", default=["medium:42"], help="scenario:seed pairs (default medium:42)")
    ap.add_argument("--baselines", action="store_true", help="the baselines on factory 42-46 instead")
    args = ap.parse_args()
    if args.baselines:
        baselines()
        return 0
    for spec in args.runs:
        scenario, _, seed = spec.partition(":")
        if not seed.isdigit():
            print(f"bench_noisy: {spec!r} is not scenario:seed", file=sys.stderr)
            return 2
        noisy(scenario, int(seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
