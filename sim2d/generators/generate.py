"""The one entry point for scenario generation: `generate(name, seed, stress, robots)`.

Why: an auditor regenerates scenario truth from `(name, seed, stress, robots)` alone, so generation is a pure
function of those values; each generator draws only from `numpy.random.default_rng` seeded with the seed and a
per-generator constant, never from `hash()` or set order. Being pure, it is memoised per process (a mission's
governor and every in-process peer ask for the same scenario): a Scenario is a frozen msgspec Struct of tuples,
scalars and read-only grids (`sim2d.scenario.frozen_grid`), so a shared instance cannot be mutated.

The robot count: the scenarios of `SIZED` (the warehouse) are generated for a robot count in `ROBOTS_RANGE`
(`robots=None`: their default); every other scenario has a fixed fleet, and asking it for a robot count is a
BadParameter, so a size is never silently ignored.
"""

from __future__ import annotations

from functools import lru_cache

from sim2d.generators.construction import CONFIGS, generate_construction
from sim2d.errors import BadParameter, UnknownScenario
from sim2d.generators.factory import generate_factory
from sim2d.generators.warehouse import DEFAULT_ROBOTS, MAX_ROBOTS, MIN_ROBOTS, generate_warehouse

__all__ = ["DEFAULT_ROBOTS", "NAMES", "ROBOTS_RANGE", "SIZED", "generate", "robot_count"]
from sim2d.scenario import Scenario

NAMES: tuple[str, ...] = ("factory", "small", "medium", "large", "xl", "warehouse")
SIZED: tuple[str, ...] = ("warehouse",)
ROBOTS_RANGE: tuple[int, int] = (MIN_ROBOTS, MAX_ROBOTS)


def robot_count(name: str, robots: int | None) -> int | None:
    """The robot count scenario `name` is generated for: `robots` (its default when None) for a sized scenario,
    None for a scenario of fixed size; BadParameter for a count out of range or given to a fixed-size one."""
    if name not in SIZED:
        if robots is not None:
            raise BadParameter("robots", robots, f"no robot count: {name} has a fixed fleet (sized scenarios: "
                                                 f"{', '.join(SIZED)})")
        return None
    if robots is None:
        return DEFAULT_ROBOTS
    lo, hi = ROBOTS_RANGE
    if isinstance(robots, bool) or not isinstance(robots, int) or not lo <= robots <= hi:
        raise BadParameter("robots", robots, f"an integer from {lo} to {hi}")
    return int(robots)


def generate(name: str, seed: int, stress: float = 0.0, robots: int | None = None) -> Scenario:
    """The scenario `name` for `seed` (a non-negative integer), `stress` in [0, 1] and, for a sized scenario,
    `robots` (see `robot_count`)."""
    if name not in NAMES:
        raise UnknownScenario(name, NAMES)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise BadParameter("seed", seed, "a non-negative integer")
    if not 0.0 <= float(stress) <= 1.0:
        raise BadParameter("stress", stress, "a number in [0, 1]")
    return _generate(name, int(seed), float(stress), robot_count(name, robots))


@lru_cache(maxsize=4)
def _generate(name: str, seed: int, stress: float, robots: int | None) -> Scenario:
    if name == "factory":
        return generate_factory(seed, stress)
    if name == "warehouse":
        assert robots is not None
        return generate_warehouse(seed, stress, robots)
    assert name in CONFIGS
    return generate_construction(name, seed, stress)
