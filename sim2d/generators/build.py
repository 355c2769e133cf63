"""Small helpers shared by the scenario generators (fleet sampling, free-point sampling, candidate robots).

Why a module of its own: the factory and construction generators draw robots and sites the same way, and every
draw must come from the scenario's seeded Generator in a fixed order for the spec to be reproducible.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sim2d.scenario import Point, Rect, Robot, cell_of

# kind -> (capabilities, power, capacity J, reserve fraction, eta_e, eta_t, sensor radius m): each a (lo, hi) range
FleetKind = tuple[tuple[str, ...], tuple[float, float], tuple[float, float], float, tuple[float, float],
                  tuple[float, float], tuple[float, float]]


def r2(x: float) -> float:
    """Round to 2 decimals (keeps the JSON short and readable; values stay exact after rounding).

    Bit for bit what `float(np.round(x, 2))` gives (numpy scales by 100, rounds half to even and divides back; the
    sign is kept so that -0.004 gives -0.0), in pure Python because the generators call it thousands of times."""
    y = float(x) * 100.0
    if not math.isfinite(y):
        return y / 100.0
    return math.copysign(round(y), y) / 100.0


def make_robot(rng: np.random.Generator, rid: str, kind: str, spec: FleetKind, start: Point) -> Robot:
    """Draw one robot of a kind from its parameter ranges."""
    caps, power, cap, reserve, eta_e, eta_t, sensor = spec
    capacity = r2(rng.uniform(*cap))
    return Robot(
        id=rid,
        kind=kind,
        capabilities=tuple(sorted(caps)),
        power=r2(rng.uniform(*power)),
        energy_capacity=capacity,
        energy_reserve=r2(reserve * capacity),
        eta_e=r2(rng.uniform(*eta_e)),
        eta_t=r2(rng.uniform(*eta_t)),
        sensor_radius=r2(rng.uniform(*sensor)),
        start=start,
    )


def free_point(
    rng: np.random.Generator, rect: Rect, blocked: npt.NDArray[np.bool_], cell_m: float, tries: int = 200
) -> Point:
    """A cell centre inside `rect` that is not blocked (falls back to the rect centre)."""
    h, w = blocked.shape
    for _ in range(tries):
        x = rng.uniform(rect.x0, rect.x1)
        y = rng.uniform(rect.y0, rect.y1)
        cx, cy = cell_of((x, y), (h, w), cell_m)
        if not blocked[cy, cx]:
            return (r2((cx + 0.5) * cell_m), r2((cy + 0.5) * cell_m))
    c = rect.center()
    return (r2(c[0]), r2(c[1]))


def candidates(caps: tuple[str, ...], robots: tuple[Robot, ...]) -> tuple[str, ...]:
    """Robots covering all of `caps` alone; if none does, robots covering any of them (a coalition is needed)."""
    need = set(caps)
    full = tuple(r.id for r in robots if need <= set(r.capabilities))
    if full:
        return full
    return tuple(r.id for r in robots if need & set(r.capabilities))
