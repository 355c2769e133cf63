"""The child process of bench/bench_scale.py: one warehouse mission at one robot count, with the chosen decision
clock; every ten epochs the decision times so far (`<ledger>.partial.json`, so a size ended by --timeout still
reports what it did), and with --profile a cProfile of the decision cycle alone."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def one(args: argparse.Namespace) -> int:
    """The child: run the mission at `--one` robots with the chosen decision clock; its summary as JSON."""
    import dataclasses

    import forestboard.app.methods as methods
    from forestboard.app.session import run_mission
    from forestboard.errors import UserError
    from forestboard.runtime import tune_gc

    tune_gc()  # what every forestboard process does (forestboard/runtime.py)
    clock = {"cpu": time.thread_time, "wall": time.perf_counter}[args.clock]
    base = methods.METHODS[args.method]

    class Clocked(type(base)):  # type: ignore[misc]
        def cycle(self, seed: int, clock_: Any = None) -> Any:
            return super().cycle(seed, clock=clock)

    methods.METHODS[args.method] = Clocked(**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)})
    profiler = _profile_decisions() if args.profile else None
    _record_partial(Path(f"{args.ledger}.partial.json"))
    try:
        result = run_mission("warehouse", args.seed, args.method, peers=args.peers, ledger=args.ledger,
                             robots=args.one)
    except UserError as err:
        print(f"bench_scale: {err}", file=sys.stderr)
        return 2
    if profiler is not None:
        _print_profile(profiler)
    print(json.dumps(result.summary()))
    return 0


def _record_partial(path: Path, every: int = 10) -> None:
    """Every `every` epochs, write the decision times so far to `path` (replaced atomically), so a size that runs
    past --timeout still reports the epochs it did, marked partial."""
    from governor.cycle.algorithm import DecisionCycle

    inner = DecisionCycle.close_epoch

    def close_epoch(self: Any, *a: Any) -> Any:
        out = inner(self, *a)
        if self.stats.epochs % every == 0:
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"epoch_decision_s": self.stats.epoch_decide, "candidates": self.stats.candidates,
                                       "decision_time_s": self.stats.t_decide}))
            tmp.replace(path)
        return out

    DecisionCycle.close_epoch = close_epoch  # type: ignore[method-assign]


def _profile_decisions() -> Any:
    """A cProfile profiler switched on around every `open_epoch` and `close_epoch` of the decision cycle (so it
    covers the decision time only: not the bus, the ledger append, the robots or the audit), timing with the
    governor thread's CPU clock (a loaded machine's preemption does not land in it)."""
    import cProfile

    from governor.cycle.algorithm import DecisionCycle

    profiler = cProfile.Profile(time.thread_time)  # the governor thread's CPU time, like --clock cpu
    for name in ("open_epoch", "close_epoch"):
        inner = getattr(DecisionCycle, name)

        def timed(self: Any, *a: Any, _inner: Any = inner) -> Any:
            profiler.enable()
            try:
                return _inner(self, *a)
            finally:
                profiler.disable()

        setattr(DecisionCycle, name, timed)
    return profiler


def _print_profile(profiler: Any) -> None:
    """Where the decision time goes, on stderr: the decision steps' cumulative shares, then the 25 functions with
    the most time of their own."""
    import io
    import pstats

    st = pstats.Stats(profiler)
    raw: dict[Any, Any] = st.stats  # type: ignore[attr-defined]
    total = sum(v[3] for k, v in raw.items() if k[2] in ("close_epoch", "open_epoch") and "algorithm" in k[0])
    print(f"profile of the decision cycle (cProfile slows it; the shares are what count): {total:.1f} s",
          file=sys.stderr)
    for k, v in sorted(raw.items(), key=lambda kv: -kv[1][3]):
        if "/governor/" in k[0] and v[3] > 0.03 * total and k[2] not in ("close_epoch", "open_epoch", "timed"):
            print(f"  {v[3]:8.2f} s  {100 * v[3] / max(total, 1e-9):5.1f}%  {k[2]} "
                  f"({'/'.join(Path(k[0]).parts[-2:])}:{k[1]})", file=sys.stderr)
    buf = io.StringIO()
    pstats.Stats(profiler, stream=buf).sort_stats("tottime").print_stats(25)
    print(buf.getvalue(), file=sys.stderr)
