"""The one entry point for scenario generation: `generate(name, seed, stress)`.

Why: an auditor regenerates scenario truth from `(name, seed, stress)` alone, so generation is a pure function of
those three values; each generator draws only from `numpy.random.default_rng` seeded with the seed and a
per-generator constant, never from `hash()` or set order. Being pure, it is memoised per process (a mission's
governor and every in-process peer ask for the same scenario): a Scenario is a frozen msgspec Struct of tuples,
scalars and read-only grids (`sim2d.scenario.frozen_grid`), so a shared instance cannot be mutated.
"""

from __future__ import annotations

from functools import lru_cache

from sim2d.generators.construction import CONFIGS, generate_construction
from sim2d.errors import BadParameter, UnknownScenario
from sim2d.generators.factory import generate_factory
from sim2d.scenario import Scenario

NAMES: tuple[str, ...] = ("factory", "small", "medium", "large", "xl")


def generate(name: str, seed: int, stress: float = 0.0) -> Scenario:
    """The scenario `name` for `seed` (a non-negative integer) and `stress` in [0, 1]."""
    if name not in NAMES:
        raise UnknownScenario(name, NAMES)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise BadParameter("seed", seed, "a non-negative integer")
    if not 0.0 <= float(stress) <= 1.0:
        raise BadParameter("stress", stress, "a number in [0, 1]")
    return _generate(name, int(seed), float(stress))


@lru_cache(maxsize=4)
def _generate(name: str, seed: int, stress: float) -> Scenario:
    if name == "factory":
        return generate_factory(seed, stress)
    assert name in CONFIGS
    return generate_construction(name, seed, stress)
