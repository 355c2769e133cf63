"""The verifier's view of the world belief B^world: the declared prior grids plus what peers reported since.

Terrain beliefs learn: `state.belief.cells` holds every cell a robot measured, its (μ, σ) per field fused by the fold
from the prior with each reading m by the Gaussian (Kalman) update of governor.state.belief,
μ' = (μ/σ² + m/s²)/(1/σ² + 1/s²), σ'² = 1/(1/σ² + 1/s²), s the declared sensor noise. This module reads
those cells over the prior, so Ω prices μ + βσ on what has been measured.

Ω evaluates a proposal's travel claim against *beliefs*, never truth (docs/design.md rule 8, Assumption 1), so this module
is the only place that reads terrain. A `Grid` is decoded from its row-major float64 LE bytes once per world; the
risk-aware per-cell cost field (μ_E + βσ_E, μ_T + βσ_T) merged with the observed cell overrides in `state.belief.cells`
once per (world, cells dict, β) — `evolve` replaces a dict whenever it writes to it, so identity is a sound version
key and one field serves every candidate of an epoch. Forbidden cells (verified-hard keepouts, live protective
holds) are derived once per constraints dict and tick. All a path is judged against is gathered once per state in a
`BeliefView`; a path's walk is remembered with the cost rows it summed and its verdict with the view it was judged
in, so re-verifying a proposal after another commit of the same epoch does not walk its path again, and a path bid
again after only the sensed or blocked cells changed is judged again without being walked again. All of it lives
in the caller's `governor.derive.cache.Derived` (each function takes `cache`; None computes afresh): this module keeps no
state of its own.

Travel model (appendix, E_trav and Δt_trav), the same convention as the sim2d planner:
    E = η_E Σ_{k=1..n} (μ_E(x_k) + β σ_E(x_k)) Δs_k,   Δt = η_T Σ_{k=1..n} (μ_T(x_k) + β σ_T(x_k)) Δs_k
over a path (x_0, ..., x_n) of 8-connected cells: x_0 is the cell the robot stands in and is not charged
(Δs_0 = 0), Δs_k is `cell_m` for an axis step and `cell_m·√2` for a diagonal step. Δt is in seconds; ticks are
⌈Δt / tick_s⌉. A diagonal step may not cut the corner of a known-blocked or forbidden cell. Where the mission has
no world (`state.belief.world is None`, synthetic missions) travel is free and any path, including the empty one, is
accepted."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from governor.derive.cache import TRAVEL_SIZE, Derived, constraint_index, remember
from governor.model import CellBelief, WorldSpec, cell_at, grid_array
from governor.state.belief import changed_cells, written_between
from governor.state.state import State

SQRT2 = math.sqrt(2.0)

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


def cell_of(world: WorldSpec, x: float, y: float, cache: Derived | None = None) -> int:
    """The cell containing (x, y) metres: iy·width + ix with ix = ⌊x / cell_m⌋ (ValueError off the map)."""
    return cell_in(belief_map(world, cache), x, y)


def cell_in(bm: BeliefMap, x: float, y: float) -> int:
    """cell_of on a decoded map."""
    cell = cell_at(bm.width, bm.height, bm.cell_m, x, y)
    if cell is None:
        raise ValueError(f"position ({x:g}, {y:g}) is off the {bm.width}x{bm.height} map")
    return cell


def cell_center(world: WorldSpec, cell: int, cache: Derived | None = None) -> tuple[float, float]:
    """The centre of `cell` in metres (ValueError off the map)."""
    bm = belief_map(world, cache)
    if not 0 <= cell < bm.n:
        raise ValueError(f"cell {cell} is off the map")
    iy, ix = divmod(cell, bm.width)
    return ((ix + 0.5) * bm.cell_m, (iy + 0.5) * bm.cell_m)


def belief(state: State, cell: int, cache: Derived | None = None) -> CellBelief:
    """The believed terrain of `cell`: the observed override if any, else the prior."""
    if state.belief.world is None:
        raise ValueError("the mission declares no world")
    override = state.belief.cells.get(cell)
    if override is not None:
        return override
    bm = belief_map(state.belief.world, cache)
    if not 0 <= cell < bm.n:
        raise ValueError(f"cell {cell} is off the map")
    me, se, mt, st = (float(v) for v in bm.prior[cell])
    return CellBelief(mu_e=me, sigma_e=se, mu_t=mt, sigma_t=st)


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


def _cost_rows(state: State, beta: float, cache: Derived | None) -> tuple[list[float], list[float]]:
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


def forbidden_cells(state: State, cache: Derived | None = None) -> frozenset[int]:
    """Cells no path may enter: verified-hard keepouts and live protective holds (cached per constraints, tick)."""
    cs = state.board.constraints
    key = (id(cs), state.clock.tick)
    hit = cache.forbidden.get(key) if cache is not None else None
    if hit is not None and hit[0] is cs:
        return hit[1]  # type: ignore[no-any-return]
    result = constraint_index(cs, state.clock.tick, cache).forbidden
    if cache is not None:
        remember(cache.forbidden, key, (cs, result))
    return result


def _walk(
    bm: BeliefMap, costs: tuple[list[float], list[float]] | None, path: Sequence[int]
) -> tuple[str | None, float, float, list[int]]:
    """One pass over a path: (reason it is off the map or not 8-connected, Σ c_E Δs, Σ c_T Δs, corner cells of its
    diagonal steps). Plain Python: for paths of tens of cells it is several times faster than numpy."""
    n = len(path)
    if n == 0:
        return "empty path", math.nan, math.nan, []
    lo, hi = min(path), max(path)
    if lo < 0 or hi >= bm.n:
        return f"cell {lo if lo < 0 else hi} is off the map", math.nan, math.nan, []
    w, axis = bm.width, bm.cell_m
    diag_m = axis * SQRT2
    ce, ct = costs if costs is not None else (None, None)
    prev = path[0]
    px = prev % w
    e = t = 0.0
    corners: list[int] = []
    for k in range(1, n):
        c = path[k]
        cx = c % w
        dx = cx - px
        dy = c - prev - dx
        if dy == w or dy == -w:
            if dx == 0:
                ds = axis
            elif dx == 1 or dx == -1:
                ds = diag_m
                corners.append(prev + dx)
                corners.append(c - dx)
            else:
                return f"step {prev}->{c} is not an 8-neighbour move", math.nan, math.nan, []
        elif dy == 0 and (dx == 1 or dx == -1):
            ds = axis
        else:
            return f"step {prev}->{c} is not an 8-neighbour move", math.nan, math.nan, []
        if ce is not None:
            e += ce[c] * ds
            t += ct[c] * ds  # type: ignore[index]
        prev, px = c, cx
    return None, e, t, corners


def surveyed_cells(world: WorldSpec, cache: Derived | None = None) -> frozenset[int] | None:
    """The cells surveyed at start (None: the declaration knows every cell), cached per world."""
    if world.surveyed is None:
        return None
    hit = cache.surveyed.get(id(world)) if cache is not None else None
    if hit is not None and hit[0] is world:
        return hit[1]  # type: ignore[no-any-return]
    cells = frozenset(world.surveyed)
    if cache is not None:
        remember(cache.surveyed, id(world), (world, cells))
    return cells


def _first_unknown(surveyed: frozenset[int], sensed: dict[int, str], path: Sequence[int]) -> int | None:
    if surveyed.issuperset(path):
        return None
    for c in path:
        if c not in surveyed and c not in sensed:
            return c
    return None


def _rows_reflect(rows: tuple[list[float], list[float]], cells: dict[int, CellBelief], world: WorldSpec,
                  beta: float, cache: Derived | None) -> bool:
    """True if `rows` are the cache's cost rows of (world, β) and reflect `cells` now."""
    if cache is None:
        return True  # fresh rows, never synced
    known = cache.rows.get((id(world), beta))
    return known is not None and known.rows is rows and known.cells is cells


class BeliefView:
    """What a path is judged against in one state: the map, the cost rows, the known-blocked, sensed, surveyed and
    forbidden cells. Built once per state (`belief_view`), so a travel query reads them without lookups."""

    __slots__ = ("world", "cells", "beta", "constraints", "tick", "bm", "rows", "blocked", "sensed", "surveyed",
                 "forbidden")

    def __init__(self, state: State, beta: float, cache: Derived | None) -> None:
        world = state.belief.world
        assert world is not None
        self.world, self.cells, self.beta = world, state.belief.cells, beta
        self.constraints, self.tick = state.board.constraints, state.clock.tick
        self.bm = belief_map(world, cache)
        self.rows = _cost_rows(state, beta, cache)  # written in place when later states are judged
        self.blocked, self.sensed = state.belief.blocked, state.belief.sensed
        self.surveyed = surveyed_cells(world, cache)
        self.forbidden = forbidden_cells(state, cache)

    def of(self, state: State, beta: float, cache: Derived | None) -> bool:
        """True if this view was built from exactly the belief inputs of `state` at `beta`, and its cost rows
        (shared, synced in place) still reflect its measured cells."""
        return (
            self.world is state.belief.world and self.cells is state.belief.cells and self.sensed is state.belief.sensed
            and self.blocked is state.belief.blocked and self.constraints is state.board.constraints and self.tick == state.clock.tick
            and self.beta == beta and _rows_reflect(self.rows, self.cells, self.world, beta, cache)
        )


def belief_view(state: State, beta: float, cache: Derived | None = None) -> BeliefView:
    """The BeliefView of `state` (the last one is remembered in `cache`); ValueError if it declares no world."""
    if state.belief.world is None:
        raise ValueError("the mission declares no world")
    hit = cache.view if cache is not None else None
    if hit is not None and hit.of(state, beta, cache):
        return hit
    view = BeliefView(state, beta, cache)
    if cache is not None:
        cache.view = view
    return view


def _passable(state: State, path: Sequence[int], corners: list[int], cache: Derived | None) -> str | None:
    world = state.belief.world
    surveyed = surveyed_cells(world, cache) if world is not None else None
    return _passable_in(surveyed, state.belief.sensed, state.belief.blocked, forbidden_cells(state, cache), path, corners)


def _passable_in(
    surveyed: frozenset[int] | None, sensed: dict[int, str], blocked: dict[int, str], forbidden: frozenset[int],
    path: Sequence[int], corners: list[int],
) -> str | None:
    unknown = _first_unknown(surveyed, sensed, path) if surveyed is not None else None
    if unknown is not None:
        return f"cell {unknown} has not been surveyed or sensed"
    if blocked and not blocked.keys().isdisjoint(path):
        return f"cell {next(c for c in path if c in blocked)} is known blocked"
    if forbidden and not forbidden.isdisjoint(path):
        return f"cell {next(c for c in path if c in forbidden)} is inside a keepout or protective hold"
    if corners and (blocked or forbidden):
        for corner in corners:
            if corner in blocked or corner in forbidden:
                return f"a diagonal step cuts the corner of blocked cell {corner}"
    return None


def path_ok(state: State, path: Sequence[int], cache: Derived | None = None) -> str | None:
    """Why `path` is not passable on the belief map (None if it is): bounds, 8-connected steps, known obstacles,
    verified-hard keepouts, protective holds, no diagonal corner cut past a blocked cell."""
    if state.belief.world is None:
        return None
    reason, _, _, corners = _walk(belief_map(state.belief.world, cache), None, path)
    return reason if reason is not None else _passable(state, path, corners, cache)


def travel(
    state: State, path: Sequence[int], beta: float, cache: Derived | None = None
) -> tuple[str | None, float, float]:
    """(reason the path is not passable or None, Σ(μ_E+βσ_E)Δs, Σ(μ_T+βσ_T)Δs) with η = 1, in one pass; the sums
    are NaN when the path is off the map or not 8-connected."""
    if state.belief.world is None:
        return None, 0.0, 0.0
    return travel_in(belief_view(state, beta, cache), path, cache)


def travel_in(view: BeliefView, path: Sequence[int], cache: Derived | None) -> tuple[str | None, float, float]:
    """travel on a state's BeliefView."""
    rows = view.rows
    key = path if type(path) is tuple else tuple(path)
    known = None
    if cache is not None:
        known = cache.travel
        if cache.travel_rows is not rows or cache.travel_cells is not view.cells:
            known.clear()  # every walk remembered was summed on other cost rows: none can be reused
            cache.travel_rows, cache.travel_cells = rows, view.cells
    hit = known.get(key) if known is not None else None
    if hit is not None and hit[0] is rows:
        if hit[1] is view:
            return hit[2]  # type: ignore[no-any-return]
        walked = hit[3]
    else:
        walked = _walk(view.bm, rows, path)
    reason, e, t, corners = walked
    if reason is None:
        reason = _passable_in(view.surveyed, view.sensed, view.blocked, view.forbidden, path, corners)
    result = (reason, e, t)
    if known is not None:
        # A path is often judged more than once: re-verification after another commit in the same epoch, an idle
        # robot bidding the same path next epoch. Its walk (the sums and corner cells) is remembered by path value
        # with the cost rows it came from (by identity, emptied when they change), and its passability with the view it was judged in: when
        # only the blocked, sensed or forbidden cells changed, the walk is reused and passability judged again.
        # Emptied whole when full (amortised O(1)) and when the cost rows change (above).
        if len(known) >= TRAVEL_SIZE:
            known.clear()
        known[key] = (rows, view, result, walked)
    return result
