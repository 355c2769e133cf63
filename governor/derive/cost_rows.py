"""The verifier's terrain arrays, split from governor.derive.beliefs (whose docstring has the travel model): a world's
decoded prior (`BeliefMap`), the risk-aware cost field μ + βσ per cell with the measured cells laid over the prior
(`cost_field`, numpy), and the `CostRows` a path walk reads — two Python lists, patched in place to the measured
cells of the state being judged from the cells its folds wrote (governor.state.belief `Cells`, `written_between`)
instead of diffing every measured cell and converting the whole map per change. All of it is kept in the caller's
`governor.derive.cache.Derived`; None computes afresh."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from governor.derive.cache import Derived, remember
from governor.model import CellBelief, WorldSpec, grid_array
from governor.state.belief import changed_cells, written_between
from governor.state.state import State

FloatArray = npt.NDArray[np.float64]


class BeliefMap:
    """A decoded world prior: dimensions and a (cells, 4) array of μ_E, σ_E, μ_T, σ_T."""

    __slots__ = ("width", "height", "cell_m", "n", "prior")

    def __init__(self, width: int, height: int, cell_m: float, prior: FloatArray) -> None:
        self.width, self.height, self.cell_m, self.n, self.prior = width, height, cell_m, width * height, prior


def belief_map(world: WorldSpec, cache: Derived | None = None) -> BeliefMap:
    """The decoded prior of `world` (remembered in `cache` by identity)."""
    hit = cache.maps.get(id(world)) if cache is not None else None
    if hit is not None and hit[0] is world:
        return hit[1]  # type: ignore[no-any-return]
    grids = (world.mu_e, world.sigma_e, world.mu_t, world.sigma_t)
    ref = world.mu_e
    for g in grids:
        if (g.width, g.height, g.cell_m) != (ref.width, ref.height, ref.cell_m):
            raise ValueError("the world's grids differ in shape or cell size")
    prior = np.stack([grid_array(g) for g in grids], axis=1)
    prior.setflags(write=False)
    bm = BeliefMap(ref.width, ref.height, float(ref.cell_m), prior)
    if cache is not None:
        remember(cache.maps, id(world), (world, bm))
    return bm


def cost_field(state: State, beta: float, cache: Derived | None = None) -> FloatArray:
    """Per-cell risk-aware costs (cells, 2): [μ_E + βσ_E, μ_T + βσ_T] with observed overrides (cached); a new
    cells dict is laid over the last field of the same world and β, writing only the cells that changed."""
    world = state.belief.world
    if world is None:
        raise ValueError("the mission declares no world")
    cells = state.belief.cells
    key = (id(world), id(cells), beta)
    hit = cache.fields.get(key) if cache is not None else None
    if hit is not None and hit[0] is world and hit[1] is cells:
        return hit[2]  # type: ignore[no-any-return]
    bm = belief_map(world, cache)
    base = _last_field(cache, world, beta)
    changed = changed_cells(base[0], cells) if base is not None else None
    if base is not None and changed is not None:
        field = base[1].copy()
    else:
        prior = bm.prior
        field = np.empty((bm.n, 2), dtype=np.float64)
        field[:, 0] = prior[:, 0] + beta * prior[:, 1]
        field[:, 1] = prior[:, 2] + beta * prior[:, 3]
        changed = list(cells.items())
    live = [(c, b) for c, b in changed if 0 <= c < bm.n]
    if live:
        idx = np.fromiter((c for c, _ in live), dtype=np.int64, count=len(live))
        vals = np.array([(b.mu_e, b.sigma_e, b.mu_t, b.sigma_t) for _, b in live], dtype=np.float64)
        field[idx, 0] = vals[:, 0] + beta * vals[:, 1]
        field[idx, 1] = vals[:, 2] + beta * vals[:, 3]
    field.setflags(write=False)
    if cache is not None:
        remember(cache.fields, key, (world, cells, field))
    return field


def _last_field(cache: Derived | None, world: WorldSpec, beta: float
                ) -> tuple[dict[int, CellBelief], FloatArray] | None:
    """The most recently remembered (cells, field) of this world and β, if any."""
    if cache is None:
        return None
    for (_, _, b), (w, cells, field) in reversed(cache.fields.items()):
        if w is world and b == beta:
            return cells, field
    return None


class CostRows:
    """cost_field as two Python lists, c_E and c_T per cell (cheap reads in `_walk`), for one world and β. They
    reflect the measured cells dict `cells`; `sync` moves them to another one by rewriting only the cells the fold
    recorded as written (`written_between`), else the cells a comparison finds changed, else all of them. The
    lists are written in place, so what was derived from them is keyed by `cells`, never by the lists."""

    __slots__ = ("world", "beta", "cells", "rows")

    def __init__(self, state: State, beta: float, cache: Derived | None) -> None:
        field = cost_field(state, beta, cache)
        self.world, self.beta, self.cells = state.belief.world, beta, state.belief.cells
        self.rows: tuple[list[float], list[float]] = (field[:, 0].tolist(), field[:, 1].tolist())

    def sync(self, cells: dict[int, CellBelief], bm: BeliefMap) -> bool:
        """Make the rows reflect `cells` (False if only a rebuild can: a measured cell was dropped)."""
        old = self.cells
        if cells is old:
            return True
        written = written_between(old, cells)
        if written is None:
            changed = changed_cells(old, cells)
            if changed is None:
                return False
            written = {c for c, _ in changed}
        ce, ct = self.rows
        beta, n, prior = self.beta, bm.n, bm.prior
        for c in written:
            if not 0 <= c < n:
                continue
            b = cells.get(c)
            if b is None:
                me, se, mt, st = (float(v) for v in prior[c])
                ce[c], ct[c] = me + beta * se, mt + beta * st
            else:
                ce[c], ct[c] = b.mu_e + beta * b.sigma_e, b.mu_t + beta * b.sigma_t
        self.cells = cells
        return True


def cost_rows(state: State, beta: float, cache: Derived | None) -> tuple[list[float], list[float]]:
    """The cost rows of `state` at `beta`: the cache's CostRows of this world and β synced to the state's measured
    cells (fresh lists when `cache` is None)."""
    if cache is None:
        return CostRows(state, beta, None).rows
    world = state.belief.world
    assert world is not None
    key = (id(world), beta)
    hit = cache.rows.get(key)
    if hit is not None and hit.world is world and hit.sync(state.belief.cells, belief_map(world, cache)):
        return hit.rows  # type: ignore[no-any-return]
    rows = CostRows(state, beta, cache)
    remember(cache.rows, key, rows)
    return rows.rows


def rows_reflect(rows: tuple[list[float], list[float]], cells: dict[int, CellBelief], world: WorldSpec,
                  beta: float, cache: Derived | None) -> bool:
    """True if `rows` are the cache's cost rows of (world, β) and reflect `cells` now."""
    if cache is None:
        return True  # fresh rows, never synced
    known = cache.rows.get((id(world), beta))
    return known is not None and known.rows is rows and known.cells is cells
