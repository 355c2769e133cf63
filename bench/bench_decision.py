"""Decision-time benchmark of the full method (the paper's "Full-method runtime instrumentation" table): runs
`ours` end to end on the construction scenarios with in-process peers and prints, per scenario, the task nodes,
decision epochs, candidate evaluations, candidates per epoch, verification seconds and total decision seconds
(median [IQR] over seeds), plus µs per candidate evaluation, ECT and repair seconds, and the paper's numbers.
Prints numbers; it is not a timed test.

    .venv/bin/python bench/bench_decision.py                 # small/medium/large × 3 seeds, xl × 1
    .venv/bin/python bench/bench_decision.py --seeds 5 --scenarios small,medium
    .venv/bin/python bench/bench_decision.py --clock wall    # perf_counter instead of governor-thread CPU time

Clock. The decision cycle's `Stats` add up clock differences around its own work (physics, peers and the bus are
outside them). `--clock cpu` (default) reads the governor thread's CPU time (`time.thread_time`), so the numbers
do not depend on what else the machine runs — in-process peers are threads of the same process, and a shared
machine preempts the governor; `--clock wall` is the wall-clock (`time.perf_counter`) that `forestboard run`
records, the paper's measure, equal to the CPU clock on an idle machine."""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


import forestboard.app.methods as methods
from forestboard.runtime import tune_gc
from forestboard.app.session import run_mission

# The paper's Table "Full-method runtime instrumentation": seeds, task nodes, epochs, candidate evaluations,
# candidates per epoch, verify (s), total (s).
PAPER: dict[str, tuple[int, float, float, float, float, float, float]] = {
    "small": (30, 76.1, 76.0, 156.0, 1.88, 1.05, 1.37),
    "medium": (30, 208.3, 159.0, 1322.5, 8.18, 16.45, 17.67),
    "large": (30, 330.0, 255.0, 7960.0, 29.86, 149.78, 153.56),
    "xl": (1, 707.0, 391.0, 13622.0, 34.84, 383.61, 386.76),
}
TARGET_TOTAL_S = {"small": 0.05, "medium": 0.25, "large": 0.75, "xl": 1.0}
TARGET_US_PER_EVAL = 30.0
CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.thread_time, "wall": time.perf_counter}


def _with_clock(clock: Callable[[], float]) -> None:
    """Make `ours` build its decision cycle with `clock` (the method itself is unchanged)."""
    base = methods.METHODS["ours"]

    class Clocked(type(base)):  # type: ignore[misc]
        def cycle(self, seed: int, clock_: Any = None) -> Any:
            return super().cycle(seed, clock=clock)

    methods.METHODS["ours"] = Clocked(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)})


def run(scenario: str, seed: int, directory: str) -> dict[str, float]:
    t0 = time.perf_counter()
    r = run_mission(scenario, seed, "ours", peers="inproc", ledger=Path(directory) / f"{scenario}-{seed}.mcap")
    st = r.stats
    return {
        "nodes": float(r.metrics.executable_nodes),
        "epochs": float(st["epochs"]),
        "cands": float(st["candidates"]),
        "per_epoch": st["candidates"] / max(1, st["epochs"]),
        "verify": st["t_verify"],
        "total": st["t_decide"],
        "us_eval": 1e6 * st["t_verify"] / max(1, st["candidates"]),
        "ect": st["t_ect"],
        "repair": st["t_repair"],
        "safe": r.metrics.safe_completion,
        "invalid": float(r.metrics.invalid),
        "wall": time.perf_counter() - t0,
    }


def med_iqr(xs: Sequence[float], fmt: str) -> str:
    if len(xs) == 1:
        return format(xs[0], fmt)
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return f"{format(statistics.median(xs), fmt)} [{format(q[0], fmt)},{format(q[2], fmt)}]"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per scenario (xl always runs one)")
    ap.add_argument("--scenarios", default="small,medium,large,xl")
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    args = ap.parse_args(argv)
    tune_gc()  # what every forestboard process does (forestboard/runtime.py)
    _with_clock(CLOCKS[args.clock])
    names = [n for n in args.scenarios.split(",") if n]
    rows: dict[str, list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            seeds = range(1 if name == "xl" else args.seeds)
            for seed in seeds:
                res = run(name, seed, tmp)
                rows.setdefault(name, []).append(res)
                print(f"# {name} seed {seed}: total {res['total']:.3f} s, verify {res['verify']:.3f} s, "
                      f"{res['cands']:.0f} evaluations, {res['us_eval']:.1f} µs/eval, safe {res['safe']:.3f}, "
                      f"invalid {res['invalid']:.0f}, run {res['wall']:.1f} s", file=sys.stderr, flush=True)
    print(f"clock: {args.clock}; median [IQR] over seeds")
    head = ("Scenario", "Seeds", "Task nodes", "Epochs", "Cand. evals", "Cand./epoch", "Verify (s)", "Total (s)",
            "µs/eval", "ECT (s)", "Repair (s)", "Paper verify", "Paper total", "Target total", "Total met",
            "µs/eval ≤ 30")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name in names:
        rs = rows[name]
        col = lambda k: [r[k] for r in rs]  # noqa: E731
        paper = PAPER.get(name)
        target = TARGET_TOTAL_S.get(name)
        total = statistics.median(col("total"))
        us = statistics.median(col("us_eval"))
        met = "—" if target is None else ("yes" if total <= target else "no")
        us_met = "yes" if us <= TARGET_US_PER_EVAL else "no"
        print("| " + " | ".join((
            name, str(len(rs)), med_iqr(col("nodes"), ".0f"), med_iqr(col("epochs"), ".0f"),
            med_iqr(col("cands"), ".0f"), med_iqr(col("per_epoch"), ".2f"), med_iqr(col("verify"), ".3f"),
            med_iqr(col("total"), ".3f"), med_iqr(col("us_eval"), ".1f"), med_iqr(col("ect"), ".3f"),
            med_iqr(col("repair"), ".3f"), f"{paper[5]:.2f}" if paper else "—", f"{paper[6]:.2f}" if paper else "—",
            f"≤ {target:.2f}" if target is not None else "—", met, us_met)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
