"""The world drives robots on the true terrain and senses what is hidden; the planner finds optimal risk-aware paths."""

from __future__ import annotations

import math

import msgspec
import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim2d import final_forest, frozen_grid, generate, known_blocked
from sim2d.errors import NoPath
from sim2d.planner import CostGrid, path_is_passable
from sim2d.scenario import Scenario, Terrain
from sim2d.world.records import Event, Observation
from sim2d.world.world import World


def _cell(p: tuple[float, float], c: float) -> tuple[int, int]:
    return (int(p[0] // c), int(p[1] // c))


def _drive_all(scn: Scenario, ticks: int) -> World:
    world = World(scn, record=True)
    grid = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m, beta=1.0)
    execs = [t for t in scn.tasks if t.kind == "executable" and t.site is not None]
    for i, r in enumerate(scn.robots):
        site = execs[(7 * i) % len(execs)].site
        assert site is not None
        world.drive(r.id, grid.plan(_cell(r.start, scn.cell_m), _cell(site, scn.cell_m), r.eta_e, r.eta_t).cells)
    world.run(ticks)
    return world


def test_same_commands_give_bit_identical_trajectories_and_energy() -> None:
    scn = generate("medium", 42)
    a, b = _drive_all(scn, 600), _drive_all(scn, 600)
    for r in scn.robots:
        assert a.history(r.id) == b.history(r.id)
        assert a.energy(r.id) == b.energy(r.id)
    assert any(a.energy(r.id) < r.energy_capacity for r in scn.robots)


def test_a_peer_world_of_one_robot_matches_its_body_in_the_full_world() -> None:
    scn = generate("small", 43)
    full = _drive_all(scn, 300)
    r = scn.robots[2]
    solo = World(scn, [r.id], record=True)
    grid = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m, beta=1.0)
    execs = [t for t in scn.tasks if t.kind == "executable" and t.site is not None]
    site = execs[14 % len(execs)].site
    assert site is not None
    solo.drive(r.id, grid.plan(_cell(r.start, scn.cell_m), _cell(site, scn.cell_m)).cells)
    solo.run(300)
    assert solo.history(r.id) == full.history(r.id)


def _flat(scn: Scenario, mu: np.ndarray) -> Scenario:
    z = np.zeros_like(mu)
    t = Terrain(mu_e=frozen_grid(mu), sigma_e=frozen_grid(z), mu_t=frozen_grid(np.ones_like(mu)),
                sigma_t=frozen_grid(z))
    truth = msgspec.structs.replace(scn.truth, terrain=t, hidden_obstacles=())
    return msgspec.structs.replace(scn, truth=truth, faults=())


def test_energy_drain_follows_the_true_field_and_equals_the_appendix_formula() -> None:
    base = generate("small", 42)
    h, w = base.grid_shape
    mu = np.full((h, w), 100.0)
    mu[20:23, :] = 900.0  # a high-cost strip across rows 20..22
    scn = _flat(base, mu)
    r = scn.robots[0]
    over = [(30, y) for y in range(10, 31)]
    beside = [(30 + k, 10) for k in range(21)]
    drains = []
    for path in (over, beside):
        world = World(scn, [r.id])
        start = world.energy(r.id)
        world.bots[r.id].x, world.bots[r.id].y = (30.5 * scn.cell_m, 10.5 * scn.cell_m)
        world.drive(r.id, path)
        recs = world.run(200)
        assert any(isinstance(e, Event) and e.kind == "arrived" for e in recs)
        drain = start - world.energy(r.id)
        assert drain == pytest.approx(world.true_trip_energy(r.id, path), rel=1e-12)
        formula = r.eta_e * sum(float(mu[y, x]) * scn.cell_m for x, y in path[1:])
        assert drain == pytest.approx(formula, rel=1e-12)
        drains.append(drain)
    assert drains[0] > drains[1] * 2


def test_a_hidden_obstacle_is_sensed_only_within_sensor_range() -> None:
    scn = generate("medium", 44)
    world = World(scn, record=True)
    grid = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m)
    ob = scn.truth.hidden_obstacles[0]
    r = scn.robots[0]
    cx, cy = ob.rect.center()
    # drive towards a free cell next to the obstacle
    goal = (int((ob.rect.x1 + 3 * scn.cell_m) // scn.cell_m), int(cy // scn.cell_m))
    world.drive(r.id, grid.plan(_cell(r.start, scn.cell_m), goal).cells)
    seen_tick = None
    for _ in range(3000):
        for rec in world.step():
            if isinstance(rec, Observation) and rec.id == ob.id and rec.robot == r.id:
                seen_tick = rec.tick
                assert rec.distance <= r.sensor_radius
        if seen_tick is not None:
            break
    assert seen_tick is not None
    hist = {t: (x, y) for t, x, y, _ in world.history(r.id)}

    def dist(p: tuple[float, float]) -> float:
        dx = max(ob.rect.x0 - p[0], 0.0, p[0] - ob.rect.x1)
        dy = max(ob.rect.y0 - p[1], 0.0, p[1] - ob.rect.y1)
        return math.hypot(dx, dy)

    assert dist(hist[seen_tick]) <= r.sensor_radius
    assert all(dist(hist[t]) > r.sensor_radius for t in hist if t < seen_tick)


def test_task_execution_takes_work_over_power_and_inspection_failure_reveals_rework() -> None:
    scn = generate("factory", 42)
    g = next(g for g in scn.truth.groundings if g.outcome == "fail")
    assert g.trigger_node is not None
    task = final_forest(scn)[g.trigger_node]  # the world executes the TRUE attributes
    r = next(r for r in scn.robots if r.id in task.candidates)
    world = World(scn, [r.id])
    world.execute(r.id, task.id)
    recs: list[Observation | Event] = []
    while not any(isinstance(e, Event) and e.task == task.id for e in recs):
        recs += world.step()
    assert world.tick == math.ceil(task.work / (r.power * scn.tick_s) - 1e-9)
    assert any(isinstance(e, Event) and e.kind == "task_failed" for e in recs)
    assert any(isinstance(o, Observation) and o.kind == "outcome" and o.grounding == g for o in recs)


def test_truth_queries_see_hidden_obstacles_the_belief_plan_ignores() -> None:
    scn = generate("large", 45)
    world = World(scn, [])
    believed = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m)
    ob = scn.truth.hidden_obstacles[0]
    y = int(ob.rect.center()[1] // scn.cell_m)
    x0, x1 = int(ob.rect.x0 // scn.cell_m) - 2, int(ob.rect.x1 // scn.cell_m) + 2
    straight = [(x, y) for x in range(x0, x1 + 1)]
    if believed.passable(straight):
        assert not world.path_passable(straight)


# ---- planner --------------------------------------------------------------------------------------------

def _oracle(cost: np.ndarray, blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    h, w = cost.shape
    g = nx.DiGraph()
    for y in range(h):
        for x in range(w):
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    nx_, ny = x + dx, y + dy
                    if (dx or dy) and 0 <= nx_ < w and 0 <= ny < h and not blocked[y, x] and not blocked[ny, nx_]:
                        if dx and dy and (blocked[y, nx_] or blocked[ny, x]):
                            continue
                        g.add_edge((x, y), (nx_, ny), weight=float(cost[ny, nx_]) * math.hypot(dx, dy))
    return float(nx.dijkstra_path_length(g, start, goal))


def test_planner_detours_around_a_wall_and_through_cheap_cells() -> None:
    mu = np.ones((5, 5))
    mu[2, 1:4] = 50.0  # an expensive band, passable
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[1:4, 2] = True  # a wall in the middle column
    grid = CostGrid(mu, np.zeros((5, 5)), mu, np.zeros((5, 5)), blocked, 1.0)
    plan = grid.plan((0, 2), (4, 2), eta_e=2.0)
    assert all(not blocked[y, x] for x, y in plan.cells)
    assert plan.energy == pytest.approx(2.0 * _oracle(mu, blocked, (0, 2), (4, 2)))
    assert path_is_passable(plan.cells, blocked)
    with pytest.raises(NoPath):
        grid.plan((0, 0), (2, 2))


def test_risk_weight_beta_avoids_uncertain_cells() -> None:
    mu = np.ones((3, 5))
    sigma = np.zeros((3, 5))
    sigma[1, 1:4] = 10.0  # the straight row is uncertain
    blocked = np.zeros((3, 5), dtype=bool)
    calm = CostGrid(mu, sigma, mu, sigma, blocked, 1.0, beta=0.0).plan((0, 1), (4, 1))
    wary = CostGrid(mu, sigma, mu, sigma, blocked, 1.0, beta=1.0).plan((0, 1), (4, 1))
    assert all(y == 1 for _, y in calm.cells)
    assert all(y != 1 for _, y in wary.cells[1:-1])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 2.0))
def test_planner_is_optimal_on_random_small_grids(seed: int, beta: float) -> None:
    rng = np.random.default_rng(seed)
    mu, sigma = rng.uniform(1, 10, (6, 7)), rng.uniform(0, 3, (6, 7))
    blocked = rng.random((6, 7)) < 0.25
    blocked[0, 0] = blocked[5, 6] = False
    grid = CostGrid(mu, sigma, mu, sigma, blocked, 2.0, beta=beta)
    cost = mu + beta * sigma
    try:
        want = 2.0 * _oracle(cost, blocked, (0, 0), (6, 5))
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        with pytest.raises(NoPath):
            grid.plan((0, 0), (6, 5))
        return
    plan = grid.plan((0, 0), (6, 5))
    assert plan.cells[0] == (0, 0) and plan.cells[-1] == (6, 5)
    assert path_is_passable(plan.cells, blocked)
    assert plan.energy == pytest.approx(want, rel=1e-9)
