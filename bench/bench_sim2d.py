"""sim2d speed: a world step of 24 robots (all driving, with sensing) on the XL map, and planning a path across the
XL map (a fresh Dijkstra per goal, and a cached goal). Prints medians; not a test.

Run: .venv/bin/python bench/bench_sim2d.py
"""

from __future__ import annotations

import statistics
import time

from sim2d import generate, known_blocked
from sim2d.planner import CostGrid
from sim2d.world.world import World


def _cell(p: tuple[float, float], c: float) -> tuple[int, int]:
    return (int(p[0] // c), int(p[1] // c))


def main() -> None:
    scn = generate("xl", 42)
    c = scn.cell_m
    t0 = time.perf_counter()
    grid = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m, beta=1.0)
    build_ms = (time.perf_counter() - t0) * 1e3
    execs = [t for t in scn.tasks if t.kind == "executable" and t.site is not None]
    far = sorted(execs, key=lambda t: -(t.site[0] + t.site[1]))  # type: ignore[index]

    fresh: list[float] = []
    cached: list[float] = []
    for i, task in enumerate(far[:60]):
        assert task.site is not None
        r = scn.robots[i % len(scn.robots)]
        goal = _cell(task.site, c)
        g = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m, beta=1.0) if i < 3 else grid
        t = time.perf_counter()
        g.plan(_cell(r.start, c), goal, r.eta_e, r.eta_t)
        fresh.append(time.perf_counter() - t)
        r2 = scn.robots[(i + 1) % len(scn.robots)]
        t = time.perf_counter()
        g.plan(_cell(r2.start, c), goal, r2.eta_e, r2.eta_t)
        cached.append(time.perf_counter() - t)

    world = World(scn)
    for i, r in enumerate(scn.robots):
        site = far[(5 * i) % len(far)].site
        assert site is not None
        world.drive(r.id, grid.plan(_cell(r.start, c), _cell(site, c)).cells)
    steps: list[float] = []
    moving: list[int] = []
    for _ in range(1500):
        moving.append(sum(1 for b in world.bots.values() if b.path))
        t = time.perf_counter()
        world.step()
        steps.append(time.perf_counter() - t)
    busy = [s for s, m in zip(steps, moving, strict=True) if m == len(scn.robots)]

    print(f"XL map {scn.grid_shape[1]}x{scn.grid_shape[0]} cells, {len(scn.robots)} robots")
    print(f"cost-grid build (once per grid version): {build_ms:.2f} ms")
    print(f"plan across XL, fresh goal (Dijkstra):   median {statistics.median(fresh) * 1e3:.2f} ms")
    print(f"plan across XL, cached goal:             median {statistics.median(cached) * 1e6:.1f} us")
    print(f"world step, 24 robots driving + sensing: median {statistics.median(busy) * 1e6:.1f} us "
          f"({len(busy)} steps with all 24 moving)")
    print(f"world step, over the whole run:          median {statistics.median(steps) * 1e6:.1f} us")


if __name__ == "__main__":
    main()
