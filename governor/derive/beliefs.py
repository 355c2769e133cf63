"""The verifier's view of the world belief B^world: the declared prior grids plus what peers reported since.

Terrain beliefs learn: `state.belief.cells` holds every cell a robot measured, its (μ, σ) per field fused by the fold
from the prior with each reading m by the Gaussian (Kalman) update of governor.state.belief,
μ' = (μ/σ² + m/s²)/(1/σ² + 1/s²), σ'² = 1/(1/σ² + 1/s²), s the declared sensor noise. This module reads
those cells over the prior, so Ω prices μ + βσ on what has been measured.

Ω evaluates a proposal's travel claim against *beliefs*, never truth (docs/design.md rule 8, Assumption 1), so this module
and its arrays module governor.derive.cost_rows are the only places that read terrain. A `Grid` is decoded from
its row-major float64 LE bytes once per world; the risk-aware per-cell costs (μ_E + βσ_E, μ_T + βσ_T) with the
measured cells laid over the prior are kept as cost rows per (world, β) and patched in place to the measured cells
of the state being judged, from the cells its folds wrote (governor.derive.cost_rows). Forbidden cells
(verified-hard keepouts, live protective holds) are derived once per constraints dict and tick. All a path is
judged against is gathered once per state in a `BeliefView`; a path's walk is remembered with the measured cells
its rows reflected and its verdict with the view it was judged in, so re-verifying a proposal after another
commit of the same epoch does not walk its path again, and a path bid again after only the sensed or blocked
cells changed is judged again without being walked again. All of it lives in the caller's
`governor.derive.cache.Derived` (each function takes `cache`; None computes afresh): this module keeps no state of
its own.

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


from governor.derive.cache import TRAVEL_SIZE, Derived, constraint_index, remember
from governor.derive.cost_rows import BeliefMap, belief_map, cost_field, cost_rows, rows_reflect
from governor.model import CellBelief, WorldSpec, cell_at
from governor.state.state import State

__all__ = [
    "BeliefMap", "BeliefView", "belief", "belief_map", "belief_view", "cell_center", "cell_in", "cell_of",
    "cost_field", "forbidden_cells", "path_ok", "surveyed_cells", "travel", "travel_in",
]

SQRT2 = math.sqrt(2.0)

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
        self.rows = cost_rows(state, beta, cache)  # written in place when later states are judged
        self.blocked, self.sensed = state.belief.blocked, state.belief.sensed
        self.surveyed = surveyed_cells(world, cache)
        self.forbidden = forbidden_cells(state, cache)

    def of(self, state: State, beta: float, cache: Derived | None) -> bool:
        """True if this view was built from exactly the belief inputs of `state` at `beta`, and its cost rows
        (shared, synced in place) still reflect its measured cells."""
        return (
            self.world is state.belief.world and self.cells is state.belief.cells and self.sensed is state.belief.sensed
            and self.blocked is state.belief.blocked and self.constraints is state.board.constraints and self.tick == state.clock.tick
            and self.beta == beta and rows_reflect(self.rows, self.cells, self.world, beta, cache)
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
