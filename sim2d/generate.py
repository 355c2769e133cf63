"""The one entry point for scenario generation: `generate(name, seed, stress)`.

Why: an auditor regenerates scenario truth from `(name, seed, stress)` alone, so generation is a pure function of
those three values; each generator draws only from `numpy.random.default_rng` seeded with the seed and a
per-generator constant, never from `hash()` or set order.
"""

from __future__ import annotations

from sim2d.construction import CONFIGS, generate_construction
from sim2d.errors import BadParameter, UnknownScenario
from sim2d.factory import generate_factory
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
    if name == "factory":
        return generate_factory(seed, float(stress))
    assert name in CONFIGS
    return generate_construction(name, seed, float(stress))
