"""Cost of one verifier evaluation at XL state size (~700 nodes, 24 robots, a 120 × 120 belief map): a typical
single-robot assignment with a 40-cell path. Prints medians in µs; not a timed test.

    .venv/bin/python bench/bench_verify.py
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import msgspec
import numpy as np

import synthetic  # bench/synthetic.py, shared with the tests
from governor.derive.beliefs import cell_of, path_ok, travel
from governor.derive.cache import Derived
from governor.derive.cost import path_cost
from governor.events import FeedbackRecorded, TerrainMeasured
from governor.fold.evolve import evolve, fold, initial_state
from governor.model import NodeState, WorldSpec, grid_from_array
from governor.proposals import TravelClaim, assignment
from governor.state.state import State
from governor.verify import verify

SIDE = 120


def xl_state() -> State:
    """A synthetic XL mission with a belief map, folded part-way, a few observed cells and obstacles."""
    rng = np.random.default_rng(0)
    mu = 1.0 + rng.random((SIDE, SIDE))
    sig = 0.3 * rng.random((SIDE, SIDE))
    world = WorldSpec(
        mu_e=grid_from_array(mu, 1.0), sigma_e=grid_from_array(sig, 1.0),
        mu_t=grid_from_array(0.5 * mu, 1.0), sigma_t=grid_from_array(sig, 1.0),
        blocked=tuple(int(c) for c in rng.choice(SIDE * SIDE, size=200, replace=False) if c // SIDE > 60),
        sensor_sigma_e=0.1, sensor_sigma_t=0.1,
    )
    decl = msgspec.structs.replace(synthetic.declaration(nodes=700, robots=24, trees=24, seed=1), world=world)
    s = evolve(initial_state(), decl)
    s = fold(s, list(synthetic.drive(s, seed=1, max_events=400)))
    cells = tuple(int(c) for c in rng.choice(SIDE * 60, size=300, replace=False))
    vals = tuple(float(v) for v in (1.0 + rng.random(2 * len(cells))))
    r = s.board.robots["r00"]
    return evolve(s, FeedbackRecorded(epoch=s.clock.epoch, robot="r00", tick=s.clock.tick, x=r.x, y=r.y, energy=r.energy,
                                      observations=(TerrainMeasured(cells=cells, values=vals),)))


def median_us(fn: Callable[[], object], n: int = 5000, batches: int = 10) -> float:
    """Median over batches of the CPU time per call (process time, so other load on the box counts less)."""
    samples = []
    per = n // batches
    for _ in range(batches):
        t0 = time.process_time()
        for _ in range(per):
            fn()
        samples.append((time.process_time() - t0) / per * 1e6)
    return statistics.median(samples)


def calibration_us() -> float:
    """A fixed pure-Python workload (sum of 1000 ints), to compare runs on boxes of different speed or load."""
    data = list(range(1000))
    return median_us(lambda: sum(data), n=20000)


def main() -> None:
    s = xl_state()
    assert s.belief.world is not None
    ready = sorted(n for n, v in s.forest.nodes.items() if v.state is NodeState.READY)
    nid = ready[0]
    attrs = s.forest.nodes[nid].attrs
    assert attrs is not None
    rid = next(r for r in sorted(s.board.robots) if set(attrs.caps) <= set(s.board.robots[r].caps))
    robot = s.board.robots[rid]
    free = s.clock.tick
    if robot.trace:  # move the node's site 39 cells from where the robot will be after its last entry
        last = max(robot.trace, key=lambda e: e.end)
        prev = s.forest.nodes[last.node].attrs
        assert prev is not None
        ox, oy, free = prev.x, prev.y, max(free, last.end)
    else:
        ox, oy = robot.x, robot.y
    gx = ox - 39 if ox >= 39 else ox + 39
    node = s.forest.nodes[nid]
    s = msgspec.structs.replace(s, forest=msgspec.structs.replace(s.forest, nodes={**s.forest.nodes, nid: msgspec.structs.replace(
        node, attrs=msgspec.structs.replace(attrs, x=gx, y=oy))}))
    attrs = s.forest.nodes[nid].attrs
    assert attrs is not None
    a, b = cell_of(s.belief.world, ox, oy), cell_of(s.belief.world, gx, oy)
    step = 1 if b > a else -1
    path = tuple(range(a, b + step, step))
    e, t = path_cost(s, s.board.robots[rid], path, 1.0)
    claim = TravelClaim(robot=rid, path=path, energy=e, ticks=t, exec_energy=attrs.energy)
    p = assignment(pid="bench", source=rid, version=s.version, node=nid, coalition=(rid,), claims=(claim,),
                   start=free, end=free + t + int(attrs.work) + 1, resources=attrs.resources)
    cache = Derived()  # one per governor, as the decision cycle holds it
    v = verify(p, s, cache=cache)
    assert v.ok, v
    bad = msgspec.structs.replace(p, claims=(msgspec.structs.replace(claim, energy=e / 2),))
    assert not verify(bad, s, cache=cache).ok
    nodes = sum(1 for n in s.forest.nodes.values() if n.executable)
    print(f"state: {len(s.forest.nodes)} nodes ({nodes} executable), {len(s.board.robots)} robots, {SIDE}x{SIDE} map, "
          f"{len(s.belief.cells)} observed cells, path {len(path)} cells")
    def make() -> object:
        fresh = tuple(list(path))  # noqa: C414  (a new tuple object, so no cache keyed by identity hits)
        return msgspec.structs.replace(p, claims=(msgspec.structs.replace(claim, path=fresh),))

    def make_and_verify() -> object:
        return verify(make(), s, cache=cache)  # type: ignore[arg-type]

    rows = [
        ("verify, first sight (new path)", lambda: 0.0),
        ("verify, again (same beliefs)", lambda: verify(p, s, cache=cache)),
        ("verify (optimistic claim)", lambda: verify(bad, s, cache=cache)),
        ("  travel() on the path", lambda: travel(s, path, 1.0, cache)),
        ("  path_ok() on the path", lambda: path_ok(s, path, cache)),
        ("calibration: sum of 1000 ints", calibration_us),
    ]
    for label, fn in rows:
        if label.startswith("verify, first sight"):  # (build a proposal + verify) − (build a proposal)
            value = min(median_us(make_and_verify) - median_us(make) for _ in range(3))
        else:
            value = fn() if fn is calibration_us else min(median_us(fn, n=5000) for _ in range(3))
        print(f"{label:32s} {value:7.1f} µs (best of 3 medians)" if fn is not calibration_us
              else f"{label:32s} {value:7.1f} µs")


if __name__ == "__main__":
    main()
