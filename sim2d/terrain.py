"""Terrain cost fields: smooth random fields for the truth, and the sparse prior the governor starts from.

Why: the appendix travel model charges eta_r^E * sum (mu_E + beta sigma_E) ds, so the benchmark needs fields with
structure (smooth variation, high-cost strips such as mud or sand bands) that a planner can exploit and a wrong
belief can mislead. Fields are made by bilinear upsampling of a coarse random lattice (numpy only, seeded
Generator), which is smooth, cheap and exactly reproducible. The prior equals the truth on surveyed cells; on
unsurveyed cells it is the field mean with an inflated sigma, so the belief is wrong exactly where truth is hidden.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim2d.scenario import FloatGrid, Terrain, grid_from_array


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], coarse: int) -> FloatGrid:
    """A smooth field in [0, 1]: a (coarse+1)^2 random lattice bilinearly upsampled to `shape`."""
    h, w = shape
    lattice = rng.random((coarse + 1, coarse + 1))
    ys = np.linspace(0.0, coarse, h, endpoint=False) + coarse / (2.0 * h)
    xs = np.linspace(0.0, coarse, w, endpoint=False) + coarse / (2.0 * w)
    y0 = np.minimum(ys.astype(np.int64), coarse - 1)
    x0 = np.minimum(xs.astype(np.int64), coarse - 1)
    fy = (ys - y0)[:, None]
    fx = (xs - x0)[None, :]
    a = lattice[y0][:, x0]
    b = lattice[y0][:, x0 + 1]
    c = lattice[y0 + 1][:, x0]
    d = lattice[y0 + 1][:, x0 + 1]
    out = a * (1 - fy) * (1 - fx) + b * (1 - fy) * fx + c * fy * (1 - fx) + d * fy * fx
    return np.asarray(out, dtype=np.float64)


def strip_mask(rng: np.random.Generator, shape: tuple[int, int], half_width: float) -> npt.NDArray[np.bool_]:
    """Cells within `half_width` cells of a random straight line across the map (a mud/sand band)."""
    h, w = shape
    angle = rng.uniform(0.0, np.pi)
    cx, cy = rng.uniform(0.25 * w, 0.75 * w), rng.uniform(0.25 * h, 0.75 * h)
    yy, xx = np.mgrid[0:h, 0:w]
    dist = np.abs((xx + 0.5 - cx) * np.sin(angle) - (yy + 0.5 - cy) * np.cos(angle))
    return np.asarray(dist <= half_width)


def make_terrain(
    rng: np.random.Generator,
    shape: tuple[int, int],
    cell_m: float,
    *,
    base_e: float,
    span_e: float,
    base_t: float,
    span_t: float,
    strips: int,
    strip_factor: float,
    coarse: int = 6,
) -> Terrain:
    """True cost fields: base + span * smooth noise, multiplied by `strip_factor` on `strips` random bands."""
    n1 = smooth_noise(rng, shape, coarse)
    n2 = smooth_noise(rng, shape, coarse)
    band = np.zeros(shape, dtype=bool)
    for _ in range(strips):
        band |= strip_mask(rng, shape, rng.uniform(1.0, 2.5))
    mult = np.where(band, strip_factor, 1.0)
    mu_e = (base_e + span_e * n1) * mult
    sigma_e = (0.08 + 0.25 * n2) * mu_e
    mu_t = (base_t + span_t * (0.6 * n1 + 0.4 * n2)) * np.where(band, 0.5 + 0.5 * strip_factor, 1.0)
    sigma_t = (0.05 + 0.2 * n2) * mu_t
    return Terrain(
        mu_e=grid_from_array(mu_e, cell_m),
        sigma_e=grid_from_array(sigma_e, cell_m),
        mu_t=grid_from_array(mu_t, cell_m),
        sigma_t=grid_from_array(sigma_t, cell_m),
    )


def make_prior(truth: Terrain, surveyed: npt.NDArray[np.bool_]) -> Terrain:
    """The governor's starting belief: truth on surveyed cells, mean with inflated sigma elsewhere."""
    cell_m = truth.mu_e.cell_m

    def belief(mu_g: FloatGrid, sg: FloatGrid) -> tuple[FloatGrid, FloatGrid]:
        mean = float(mu_g.mean())
        spread = float(mu_g.std())
        mu = np.where(surveyed, mu_g, mean)
        sigma = np.where(surveyed, sg, float(sg.mean()) + spread)
        return mu, sigma

    me, se = belief(truth.mu_e.array(), truth.sigma_e.array())
    mt, st = belief(truth.mu_t.array(), truth.sigma_t.array())
    return Terrain(
        mu_e=grid_from_array(me, cell_m),
        sigma_e=grid_from_array(se, cell_m),
        mu_t=grid_from_array(mt, cell_m),
        sigma_t=grid_from_array(st, cell_m),
    )


def disc_mask(shape: tuple[int, int], centers: list[tuple[float, float]], radius_cells: float) -> npt.NDArray[np.bool_]:
    """Cells whose centre lies within `radius_cells` of any centre (given in cell units)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    mask = np.zeros(shape, dtype=bool)
    for cx, cy in centers:
        mask |= (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= radius_cells**2
    return mask
