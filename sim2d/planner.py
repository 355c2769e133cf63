"""Risk-aware grid path planning with the appendix travel model.

Cost of a path P = (x_0, ..., x_n) of cells for robot r (appendix, E_trav and Delta t_trav):
    E = eta_r^E * sum_{k=1..n} (mu_E(x_k) + beta sigma_E(x_k)) * ds_k
    T = eta_r^T * sum_{k=1..n} (mu_T(x_k) + beta sigma_T(x_k)) * ds_k
where ds_k = |x_k - x_{k-1}| is `cell_m` or `sqrt(2) cell_m` (8-connected moves; a diagonal may not cut the corner
of a blocked cell) and the start cell is not charged. The planner minimises E (eta_r^E is a constant factor, so
the optimal path is shared by every robot and only the reported numbers are scaled); T is reported along it.

Why this structure is fast: the grid's 8-neighbour graph is built once per `CostGrid` (one grid version) as a
sparse matrix of the *reversed* edges; a single `scipy.sparse.csgraph.dijkstra` from a goal then gives every
cell's next hop towards it (only the hops are kept), cached per goal, so the robots bidding for the same task in
an epoch share one search (about 2 ms over the 120 x 120 XL map) and each path is read off in microseconds; a path
and its cost are
memoised per (start, goal), since idle robots bid from the same cell for the same goals epoch after epoch. The
planner takes any grid — truth or a robot's belief — so peers plan on what they believe.

Planners that often hold the same belief (the robot peers of one in-process mission: every robot learns the
same reported obstacles from the ledger) can share their grids through one `GridCache`, keyed by the grid's
content (prior fields, blocked mask, cell size, beta): a plan depends on nothing else, so sharing changes no
answer, while the graph, the per-goal searches and the path memo are built once instead of once per robot. A
grid guards its caches with a lock, since such planners may run in threads.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from collections.abc import Sequence

import msgspec
import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from sim2d.errors import NoPath
from sim2d.scenario import Cell, FloatGrid, Terrain

_MOVES = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
SQRT2 = math.sqrt(2.0)


class Plan(msgspec.Struct, frozen=True, kw_only=True):
    """A planned path and its predicted travel cost for one robot."""

    cells: tuple[Cell, ...]
    energy: float
    time_s: float
    length_m: float


class CostGrid:
    """One version of a cost map (mu + beta sigma, blocked cells) with its search graph and per-goal cache."""

    def __init__(
        self,
        mu_e: FloatGrid,
        sigma_e: FloatGrid,
        mu_t: FloatGrid,
        sigma_t: FloatGrid,
        blocked: npt.NDArray[np.bool_],
        cell_m: float,
        beta: float = 0.0,
        cache_size: int = 512,
    ) -> None:
        self.shape: tuple[int, int] = (int(mu_e.shape[0]), int(mu_e.shape[1]))
        self.cell_m = float(cell_m)
        self.beta = float(beta)
        self.cost_e: FloatGrid = np.maximum(np.asarray(mu_e + beta * sigma_e, dtype=np.float64), 1e-9)
        self.cost_t: FloatGrid = np.maximum(np.asarray(mu_t + beta * sigma_t, dtype=np.float64), 1e-9)
        self.blocked = np.asarray(blocked, dtype=bool)
        self._graph = self._reversed_graph()
        self._cache: OrderedDict[int, npt.NDArray[np.signedinteger]] = OrderedDict()
        self._index_type = np.int16 if self.shape[0] * self.shape[1] <= np.iinfo(np.int16).max else np.int32
        self._cache_size = cache_size
        self._paths: dict[tuple[int, int], tuple[tuple[Cell, ...], float, float, float]] = {}
        self._lock = threading.RLock()

    @classmethod
    def from_terrain(cls, terrain: Terrain, blocked: npt.NDArray[np.bool_], cell_m: float,
                     beta: float = 0.0) -> CostGrid:
        """A cost grid over a `Terrain` (truth or belief) of `cell_m`-metre cells."""
        return cls(terrain.mu_e, terrain.sigma_e, terrain.mu_t, terrain.sigma_t, blocked, cell_m, beta)

    def _reversed_graph(self) -> csr_matrix:
        h, w = self.shape
        idx = np.arange(h * w).reshape(h, w)
        flat_cost = self.cost_e.ravel()
        blk = self.blocked
        rows, cols, data = [], [], []
        for dy, dx in _MOVES:
            ys, yd = slice(max(0, -dy), h - max(0, dy)), slice(max(0, dy), h + min(0, dy))
            xs, xd = slice(max(0, -dx), w - max(0, dx)), slice(max(0, dx), w + min(0, dx))
            src, dst = idx[ys, xs].ravel(), idx[yd, xd].ravel()
            ok = ~blk[ys, xs].ravel() & ~blk[yd, xd].ravel()
            if dx and dy:
                ok &= ~blk[yd, xs].ravel() & ~blk[ys, xd].ravel()
            step = (SQRT2 if dx and dy else 1.0) * self.cell_m
            rows.append(dst[ok])
            cols.append(src[ok])
            data.append(flat_cost[dst[ok]] * step)
        n = h * w
        return csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))

    def _search(self, goal: int) -> npt.NDArray[np.signedinteger]:
        """The next hop towards `goal` of every cell (negative where there is none), searched once per goal.

        Only the predecessors are kept (a cell reaches the goal iff it has a next hop, or is the goal), in the
        smallest integer type that holds a cell index: a cached search costs 2 bytes a cell on maps up to 32,767
        cells instead of 12."""
        with self._lock:
            hit = self._cache.get(goal)
            if hit is not None:
                self._cache.move_to_end(goal)
                return hit
            pred = dijkstra(self._graph, directed=True, indices=goal, return_predecessors=True)[1]
            out = np.asarray(pred, dtype=self._index_type)
            self._cache[goal] = out
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
            return out

    def plan(self, start: Cell, goal: Cell, eta_e: float = 1.0, eta_t: float = 1.0) -> Plan:
        """The minimum-energy path from `start` to `goal` (cells as (cx, cy)); raises NoPath."""
        h, w = self.shape
        sx, sy = start
        gx, gy = goal
        if not (0 <= sx < w and 0 <= sy < h and 0 <= gx < w and 0 <= gy < h):
            raise NoPath(start, goal)
        if self.blocked[sy, sx] or self.blocked[gy, gx]:
            raise NoPath(start, goal)
        g = gy * w + gx
        s = sy * w + sx
        known = self._paths.get((s, g))
        if known is None:
            with self._lock:
                known = self._walk(s, g, start, goal)
        cells, e, t, length = known
        return Plan(cells=cells, energy=eta_e * e, time_s=eta_t * t, length_m=length)

    def _walk(self, s: int, g: int, start: Cell, goal: Cell) -> tuple[tuple[Cell, ...], float, float, float]:
        """The cells from cell index `s` to `g` along the goal's search tree and their unscaled (E, T, length),
        memoised per (start, goal): a grid is one version of the map, so the answer never changes."""
        w = self.shape[1]
        pred = self._search(g)
        if s != g and pred[s] < 0:
            raise NoPath(start, goal)
        hops = memoryview(pred)  # indexing a memoryview gives ints, several times faster than numpy scalars
        path = [s]
        node = s
        while node != g:
            node = hops[node]
            path.append(node)
        cells = tuple((n % w, n // w) for n in path)
        out = (cells, *self.path_cost(cells))
        if len(self._paths) >= 64 * self._cache_size:
            self._paths.clear()
        self._paths[(s, g)] = out
        return out

    def path_cost(self, cells: Sequence[Cell]) -> tuple[float, float, float]:
        """(E, T, length) of a given cell path with eta = 1 under this grid's costs."""
        if len(cells) < 2:
            return (0.0, 0.0, 0.0)
        arr = np.asarray(cells, dtype=np.int64)
        d = np.abs(np.diff(arr, axis=0))
        ds = np.where((d[:, 0] > 0) & (d[:, 1] > 0), SQRT2, 1.0) * self.cell_m
        xs, ys = arr[1:, 0], arr[1:, 1]
        return (float(np.sum(self.cost_e[ys, xs] * ds)), float(np.sum(self.cost_t[ys, xs] * ds)), float(ds.sum()))

    def passable(self, cells: Sequence[Cell]) -> bool:
        """True if the path stays on the map, avoids blocked cells, moves 8-connected and cuts no blocked corner."""
        return path_is_passable(cells, self.blocked)


class GridCache:
    """Cost grids by content, shared by the planners handed this cache (the most recently used `size` kept)."""

    def __init__(self, size: int = 8) -> None:
        self._size = size
        self._grids: OrderedDict[bytes, CostGrid] = OrderedDict()
        self._lock = threading.Lock()

    def grid(self, mu_e: FloatGrid, sigma_e: FloatGrid, mu_t: FloatGrid, sigma_t: FloatGrid,
             blocked: npt.NDArray[np.bool_], cell_m: float, beta: float = 0.0) -> CostGrid:
        """The CostGrid of these fields and blocked mask: the cached one when the content is the same."""
        mask = np.asarray(blocked, dtype=bool)
        digest = hashlib.blake2b(repr((mask.shape, float(cell_m), float(beta))).encode(), digest_size=32)
        for part in (mu_e, sigma_e, mu_t, sigma_t):
            digest.update(np.ascontiguousarray(part, dtype=np.float64).tobytes())
        digest.update(np.packbits(mask).tobytes())
        key = digest.digest()
        with self._lock:
            grid = self._grids.get(key)
            if grid is None:
                grid = CostGrid(mu_e, sigma_e, mu_t, sigma_t, mask, cell_m, beta)
                self._grids[key] = grid
                if len(self._grids) > self._size:
                    self._grids.popitem(last=False)
            else:
                self._grids.move_to_end(key)
            return grid


def path_is_passable(cells: Sequence[Cell], blocked: npt.NDArray[np.bool_]) -> bool:
    """True if every cell is on the map and free, each move is one 8-neighbour step, and no diagonal cuts a corner."""
    h, w = blocked.shape
    prev: Cell | None = None
    for cx, cy in cells:
        if not (0 <= cx < w and 0 <= cy < h) or blocked[cy, cx]:
            return False
        if prev is not None:
            dx, dy = cx - prev[0], cy - prev[1]
            if max(abs(dx), abs(dy)) > 1:
                return False
            if dx and dy and (blocked[prev[1], cx] or blocked[cy, prev[0]]):
                return False
        prev = (cx, cy)
    return True
