"""What the world's and the generators' shortcuts must keep: sensed free cells are exactly the free cells of the
disc around the robot's cell centre at that tick, a skipped space step changes no body, a memoised scenario is
one immutable object, and the pure-Python 2-decimal rounding is numpy's to the bit."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from sim2d import generate, known_blocked
from sim2d.generators.build import r2
from sim2d.planner import CostGrid
from sim2d.scenario import Fault, Rect, Scenario
from sim2d.world.world import World


def _cell(p: tuple[float, float], c: float) -> tuple[int, int]:
    return (int(p[0] // c), int(p[1] // c))


def _brute_free_near(world: World, scn: Scenario, rid: str) -> tuple[int, ...]:
    h, w = scn.grid_shape
    c = scn.cell_m
    x, y = world.pose(rid)
    hx, hy = min(w - 1, max(0, int(x // c))), min(h - 1, max(0, int(y // c)))
    r = scn.robot(rid).sensor_radius
    blocked = world.blocked_now()
    return tuple(cy * w + cx for cy in range(h) for cx in range(w)
                 if ((cx - hx) * c) ** 2 + ((cy - hy) * c) ** 2 <= r * r and not blocked[cy, cx])


def _driven(scn: Scenario) -> tuple[World, str]:
    r = scn.robots[0]
    world = World(scn, [r.id])
    grid = CostGrid.from_terrain(scn.prior, known_blocked(scn), scn.cell_m, beta=1.0)
    site = next(t.site for t in scn.tasks if t.kind == "executable" and t.site is not None)
    world.drive(r.id, grid.plan(_cell(r.start, scn.cell_m), _cell(site, scn.cell_m), r.eta_e, r.eta_t).cells)
    return world, r.id


@pytest.mark.parametrize("name", ["factory", "medium"])
def test_free_cells_near_are_the_free_cells_of_the_disc_around_the_cell_centre(name: str) -> None:
    scn = generate(name, 42)
    # a path block appears on the robot's start cell area at tick 20 and goes away at tick 60
    x, y = scn.robots[0].start
    block = Fault(id="pb.test", kind="path_block", tick=20, lifetime=40,
                  rect=Rect(x0=x - 3 * scn.cell_m, y0=y - 3 * scn.cell_m, x1=x + 3 * scn.cell_m, y1=y + 3 * scn.cell_m))
    scn = msgspec.structs.replace(scn, faults=(*scn.faults, block))
    world, rid = _driven(scn)
    versions = [world.blocking_version]
    for _ in range(120):
        world.step()
        got = world.free_cells_near(rid)
        assert got == _brute_free_near(world, scn, rid)
        blocked = world.blocked_now()
        assert not any(blocked.flat[c] for c in got)  # everything reported free is truly free now
        versions.append(world.blocking_version)
    assert versions[19] == versions[0] and versions[20] == versions[0] + 1 and versions[60] == versions[0] + 2


def test_a_skipped_space_step_changes_no_body() -> None:
    scn = generate("factory", 42)
    a, rid = _driven(scn)
    b, _ = _driven(scn)
    skipped = 0
    for _ in range(400):
        a.step()
        b.step()
        if not any(bot.moving for bot in b.bots.values()):
            b.space.step(b.dt)  # the step `b` left out
            skipped += 1
    assert skipped > 0
    for bot_a, bot_b in zip(a.bots.values(), b.bots.values(), strict=True):
        assert tuple(bot_a.body.position) == tuple(bot_b.body.position)
        assert tuple(bot_a.body.velocity) == tuple(bot_b.body.velocity)
    assert a.pose(rid) == b.pose(rid)


def _fingerprint(w: World) -> list[object]:
    return [w.tick, w.blocking_version] + [(b.x, b.y, b.energy, b.down_until, len(b.path), b.task is not None)
                                            for b in w.bots.values()]


@pytest.mark.parametrize("name", ["factory", "medium"])
def test_skipping_quiet_ticks_is_exactly_stepping_them(name: str) -> None:
    scn = generate(name, 44)
    stepped, rid = _driven(scn)
    jumped, _ = _driven(scn)
    skips = 0
    for _ in range(6000):
        quiet = jumped.quiet_until(jumped.tick + 200)
        if quiet > jumped.tick:
            for _ in range(quiet - stepped.tick):
                assert stepped.step() == []  # every skipped tick was really silent
            jumped.skip_to(quiet)
            skips += 1
        else:
            assert stepped.step() == jumped.step()
        assert _fingerprint(stepped) == _fingerprint(jumped)
    assert skips > 0 and any(f.kind in ("hazard", "path_block") for f in scn.faults)
    with pytest.raises(ValueError):
        moving, _ = _driven(scn)
        moving.skip_to(moving.tick + 5)  # it is driving: the ticks are not quiet


def _assert_immutable(value: object, path: str) -> None:
    if isinstance(value, msgspec.Struct):
        assert type(value).__struct_config__.frozen, path
        for f in value.__struct_fields__:
            _assert_immutable(getattr(value, f), f"{path}.{f}")
    elif isinstance(value, tuple):
        for i, v in enumerate(value):
            _assert_immutable(v, f"{path}[{i}]")
    elif isinstance(value, np.ndarray):
        assert not value.flags.writeable, path
    else:
        assert value is None or isinstance(value, (str, int, float, bool, bytes)), (path, type(value))


@pytest.mark.parametrize("name", ["factory", "medium"])
def test_a_memoised_scenario_is_one_deeply_immutable_object(name: str) -> None:
    scn = generate(name, 42)
    assert generate(name, 42, 0.0) is scn
    assert generate(name, 43) is not scn
    _assert_immutable(scn, "scenario")
    with pytest.raises(ValueError, match="read-only"):
        scn.truth.terrain.mu_e[:] = -1.0  # a shared grid is read-only: whoever needs to write takes a copy
    assert float(generate(name, 42).truth.terrain.mu_e.min()) >= 0.0


def test_r2_is_numpys_two_decimal_round_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    values = [*rng.uniform(0.0, 1e5, 20000), *rng.uniform(-5.0, 5.0, 20000), *(k / 100 + 0.005 for k in range(-3000, 30000)),
              2.675, 1.005, 0.125, -0.004, 0.004, -0.0, 0.0, 1e300, -1e300, math.inf, -math.inf, np.float64(12.345)]
    for x in values:
        want = float(np.round(x, 2))
        got = r2(x)
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), x
    assert math.isnan(r2(math.nan))
