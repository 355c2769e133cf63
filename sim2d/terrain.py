"""Terrain cost fields: smooth random fields for the truth, and the sparse prior the governor starts from.

Why: the appendix travel model charges eta_r^E * sum (mu_E + beta sigma_E) ds, so the benchmark needs fields with
structure (smooth variation, high-cost strips such as mud or sand bands) that a planner can exploit and a wrong
belief can mislead. Fields are made by bilinear upsampling of a coarse random lattice (numpy only, seeded
Generator), which is smooth, cheap and exactly reproducible. The prior equals the truth on surveyed cells; on
unsurveyed cells it is the field mean with an inflated sigma, so the belief is wrong exactly where truth is hidden.

An honest survey. A survey cannot see a hidden obstacle, but it can say where one may lie: `survey_suspects`
declares suspect discs — one around each hidden obstacle, centred off it by up to two cells and reaching one to
three cells beyond the obstacle and its neighbours (so the disc, not the obstacle's shape, is what the
declaration shows), plus false alarms (half as many, at random, where nothing is hidden). Suspect cells are not
declared surveyed (nobody may drive there before sensing it), and the prior σ is raised by the field's spread on
them and on a two-cell margin around them (`make_prior(..., suspect)`), surveyed or not, so a risk-aware price
μ + βσ keeps clear of suspect ground where a β = 0 price does not. The suspects come from their own Generator
(seeded from the scenario seed), so the rest of a scenario is drawn exactly as before, and the truth is unchanged.

The terrain sensor. A robot measures the true μ_E and μ_T of the cells it senses with Gaussian noise of standard
deviation s = SENSOR_REL × the mean of the *prior* field (`sensor_noise`: a declared, not a secret, quantity), read
to a resolution of 1e-3 J/m and 1e-4 s/m and never below zero (`measure`). The noise of a reading is a pure
function of (seed, robot id, cell) — a SplitMix64 hash of the three gives two uniforms, Box–Muller two normals —
so a re-run, an answer repeated after a restart, or the same robot in another process reads the same value, and
no shared random stream makes it depend on timing or on the order in which robots sense.
"""

from __future__ import annotations

import hashlib

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from sim2d.scenario import FloatGrid, Terrain, frozen_grid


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
    return Terrain(mu_e=frozen_grid(mu_e), sigma_e=frozen_grid(sigma_e), mu_t=frozen_grid(mu_t),
                   sigma_t=frozen_grid(sigma_t))


def make_prior(truth: Terrain, surveyed: npt.NDArray[np.bool_],
               suspect: npt.NDArray[np.bool_] | None = None) -> Terrain:
    """The governor's starting belief: truth on surveyed cells, mean with inflated sigma elsewhere; sigma raised by
    the field's spread on suspect cells and a two-cell margin around them."""
    risky = None if suspect is None or not suspect.any() else ndimage.binary_dilation(suspect, iterations=2)

    def belief(mu_g: FloatGrid, sg: FloatGrid) -> tuple[FloatGrid, FloatGrid]:
        mean = float(mu_g.mean())
        spread = float(mu_g.std())
        mu = np.where(surveyed, mu_g, mean)
        sigma = np.where(surveyed, sg, float(sg.mean()) + spread)
        if risky is not None:
            sigma = np.where(risky, sigma + spread, sigma)
        return mu, sigma

    me, se = belief(truth.mu_e, truth.sigma_e)
    mt, st = belief(truth.mu_t, truth.sigma_t)
    return Terrain(mu_e=frozen_grid(me), sigma_e=frozen_grid(se), mu_t=frozen_grid(mt),
                   sigma_t=frozen_grid(st))


def disc_mask(shape: tuple[int, int], centers: list[tuple[float, float]], radius_cells: float) -> npt.NDArray[np.bool_]:
    """Cells whose centre lies within `radius_cells` of any centre (given in cell units)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    mask = np.zeros(shape, dtype=bool)
    for cx, cy in centers:
        mask |= (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= radius_cells**2
    return mask


SENSOR_REL = 0.05
_GOLDEN, _M1, _M2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def sensor_noise(prior: Terrain) -> tuple[float, float]:
    """(s_E, s_T): the terrain sensor's standard deviations, SENSOR_REL times the prior mean of μ_E and μ_T."""
    return (round(SENSOR_REL * float(prior.mu_e.mean()), 6), round(SENSOR_REL * float(prior.mu_t.mean()), 6))


def _mix(x: npt.NDArray[np.uint64]) -> npt.NDArray[np.uint64]:
    """SplitMix64's finaliser, elementwise (uint64 arithmetic wraps)."""
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return np.asarray(x ^ (x >> np.uint64(31)), dtype=np.uint64)


def sensor_normals(seed: int, robot_id: str, cells: npt.NDArray[np.int64]) -> tuple[FloatGrid, FloatGrid]:
    """Two standard normals per cell, a pure function of (seed, robot id, cell)."""
    rkey = int.from_bytes(hashlib.blake2b(robot_id.encode(), digest_size=8).digest(), "little")
    with np.errstate(over="ignore"):
        key = _mix(np.array([seed % 2**64], dtype=np.uint64)) ^ np.uint64(rkey)
        base = _mix(key ^ (np.asarray(cells, dtype=np.uint64) * np.uint64(2)))
        u1 = ((_mix(base) >> np.uint64(11)).astype(np.float64) + 1.0) * 2.0**-53  # (0, 1]
        u2 = (_mix(base ^ np.uint64(1)) >> np.uint64(11)).astype(np.float64) * 2.0**-53  # [0, 1)
    r = np.sqrt(-2.0 * np.log(u1))
    return r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)


def measure(mu_e: FloatGrid, mu_t: FloatGrid, cells: npt.NDArray[np.int64], noise: tuple[float, float], seed: int,
            robot_id: str) -> tuple[list[float], list[float]]:
    """Robot `robot_id`'s readings (m_E, m_T) of the true fields at the flat `cells` (see the module docstring)."""
    z_e, z_t = sensor_normals(seed, robot_id, cells)
    m_e = np.maximum(mu_e.ravel()[cells] + noise[0] * z_e, 0.0).round(3)
    m_t = np.maximum(mu_t.ravel()[cells] + noise[1] * z_t, 0.0).round(4)
    return m_e.tolist(), m_t.tolist()


def survey_suspects(seed: int, shape: tuple[int, int], hidden: list[npt.NDArray[np.bool_]]) -> npt.NDArray[np.bool_]:
    """Suspect cells: a disc over each hidden obstacle's mask (dilated by one cell), jittered and widened, plus
    len(hidden) // 2 false-alarm discs (see the module docstring)."""
    rng = np.random.default_rng([seed, 5150])
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    out = np.zeros(shape, dtype=bool)
    for mask in hidden:
        ys, xs = np.nonzero(ndimage.binary_dilation(mask))
        if ys.size == 0:
            continue
        cx, cy = xs.mean() + 0.5 + rng.uniform(-2.0, 2.0), ys.mean() + 0.5 + rng.uniform(-2.0, 2.0)
        reach = float(np.sqrt(((xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2).max())) + rng.uniform(1.0, 3.0)
        out |= (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= reach**2
    for _ in range(len(hidden) // 2):
        cx, cy, reach = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(2.0, 5.0)
        out |= (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= reach**2
    return out
