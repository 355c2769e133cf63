"""Median wall-clock of frontier, ECT derivation and hard closure on an XL-sized synthetic mission (704 nodes,
24 robots), at the declaration and part-way through a drive."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import synthetic  # bench/synthetic.py, shared with the tests
from governor.derive.ect import derive_ect, ect_summary, hard_closure
from governor.fold.evolve import evolve, fold, initial_state
from governor.derive.frontier import frontier
from governor.derive.scope import affected_scope, outside_scope_bytes
from governor.state.state import State


def _median_us(fn: Callable[[], object], repeat: int = 200) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def _states() -> dict[str, State]:
    declared = evolve(initial_state(), synthetic.declaration(nodes=704, robots=24, trees=24, seed=1))
    driven = fold(declared, synthetic.drive(declared, seed=1, max_events=3000))
    return {"declared": declared, "driven": driven}


def _report(name: str, s: State) -> None:
    ect = derive_ect(s)
    some = [u.anchor for u in ect.units[:: max(1, len(ect.units) // 5)]]
    disturbed = [n for n in sorted(s.forest.nodes) if s.forest.nodes[n].executable][:3]
    scope = affected_scope(s, ect, disturbed)
    print(f"{name}: {len(s.forest.nodes)} nodes, {ect_summary(ect)}, scope {len(scope.scope)} nodes")
    print(f"  frontier        {_median_us(lambda: frontier(s)):8.1f} us  ({len(frontier(s))} nodes)")
    print(f"  derive_ect      {_median_us(lambda: derive_ect(s)):8.1f} us")
    print(f"  hard_closure    {_median_us(lambda: hard_closure(ect, some)):8.1f} us")
    print(f"  affected_scope  {_median_us(lambda: affected_scope(s, ect, disturbed)):8.1f} us")
    print(f"  outside_bytes   {_median_us(lambda: outside_scope_bytes(s, scope), 50):8.1f} us")


def main() -> None:
    for name, s in _states().items():
        _report(name, s)


if __name__ == "__main__":
    main()
