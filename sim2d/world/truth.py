"""The world's truth as it changes: which cells are blocked now (the static map's truth plus the path blocks and
hazards in force), which scheduled faults start or end at a tick, and how a finished task turns out.

The dynamic blocking is recomputed only on a tick at which a fault starts or ends (`faults_due` is the first
such tick), and `blocking_version` counts its changes, so callers can cache truth queries on it; the cells truly
free near a cell are cached per (radius, cell) on the static truth and filtered by the dynamic blocking.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from sim2d.planner import path_is_passable
from sim2d.scenario import Cell, Fault, Grounding, Scenario, rect_mask, true_blocked

Disc = tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]


class Truth:
    """The true blocking of the scenario's map over time, its fault schedule and its task outcomes."""

    def __init__(self, scn: Scenario) -> None:
        self.scn = scn
        self.shape = scn.grid_shape
        self.cell_m = scn.cell_m
        self.static_blocked = true_blocked(scn)
        self.dyn_blocked = np.zeros(self.shape, dtype=bool)
        self.dyn_cells: frozenset[int] = frozenset()  # flat indices of the cells dyn_blocked marks
        self.blocking_version = 0  # incremented whenever the dynamic blocking (path blocks, hazards) changes
        self.hazard_version = 0
        self.active: dict[str, Fault] = {}
        self.faults_due: float = -math.inf  # the first tick at which `apply_faults` may have anything to do
        self._faults = sorted(scn.faults, key=lambda f: (f.tick, f.id))
        self._fault_i = 0
        self._failing: dict[str, int] = {}
        self._disc: dict[float, Disc] = {}
        self._free_near: dict[tuple[float, int], tuple[int, ...]] = {}
        self._outcome_reveals: dict[tuple[str, str], list[Grounding]] = {}
        for g in scn.truth.groundings:
            if g.trigger == "outcome" and g.trigger_node is not None and g.outcome is not None:
                self._outcome_reveals.setdefault((g.trigger_node, g.outcome), []).append(g)
        self._fails_in_truth = {g.trigger_node for g in scn.truth.groundings if g.outcome == "fail"}

    def blocked_now(self) -> npt.NDArray[np.bool_]:
        """True blocking at the current tick: static truth plus active path blocks and hazards."""
        return self.static_blocked | self.dyn_blocked

    def path_passable(self, cells: Sequence[Cell], tick: int | None = None) -> bool:
        """The path avoids every obstacle and, at `tick` (default now), every active path block and hazard."""
        blocked = self.static_blocked if tick is None and not self.dyn_blocked.any() else self._blocked_at(tick)
        return path_is_passable(cells, blocked)

    def _blocked_at(self, tick: int | None) -> npt.NDArray[np.bool_]:
        if tick is None:
            return self.blocked_now()
        rects = [f.rect for f in self.scn.faults if f.rect is not None and _active_at(f, tick)]
        return self.static_blocked | rect_mask(rects, self.shape, self.cell_m)

    def free_near(self, r: float, here: int) -> tuple[int, ...]:
        """Flat indices, ascending, of the cells truly free now whose centre lies within `r` of cell `here`'s."""
        key = (r, here)
        cells = self._free_near.get(key)
        if cells is None:
            cells = self._static_free_near(r, here)
            self._free_near[key] = cells
        dyn = self.dyn_cells
        if dyn:
            return tuple(c for c in cells if c not in dyn)
        return cells

    def _static_free_near(self, r: float, here: int) -> tuple[int, ...]:
        disc = self._disc.get(r)
        if disc is None:
            c = self.cell_m
            k = int(r // c) + 1
            dy, dx = np.mgrid[-k : k + 1, -k : k + 1]
            near = (dx * c) ** 2 + (dy * c) ** 2 <= r * r
            disc = (dy[near].astype(np.int64), dx[near].astype(np.int64))
            self._disc[r] = disc
        h, w = self.shape
        ys, xs = disc[0] + here // w, disc[1] + here % w
        inside = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        ys, xs = ys[inside], xs[inside]
        free = ~self.static_blocked[ys, xs]
        return tuple(sorted((ys[free] * w + xs[free]).tolist()))

    def reschedule(self, faults: Sequence[Fault]) -> None:
        """Take `faults` as the schedule from now on (a fork's revised one): the faults already started keep their
        course, the others of `faults` start when due."""
        started = self._faults[:self._fault_i]
        ids = {f.id for f in started}
        self._faults = started + sorted((f for f in faults if f.id not in ids), key=lambda f: (f.tick, f.id))
        self.faults_due = self._next_due()

    def apply_faults(self, tick: int) -> list[Fault]:
        """Start and end the faults due by `tick`; the robot faults (breakdowns, anomalies...) that start, in order."""
        if tick < self.faults_due:
            return []  # no scheduled fault starts and no active one expires before `faults_due`
        changed = False
        for fid in [f for f, fault in self.active.items() if fault.lifetime is not None
                    and tick >= fault.tick + fault.lifetime]:
            del self.active[fid]
            changed = True
        on_robots: list[Fault] = []
        while self._fault_i < len(self._faults) and self._faults[self._fault_i].tick <= tick:
            f = self._faults[self._fault_i]
            self._fault_i += 1
            if f.kind in ("path_block", "hazard"):
                self.active[f.id] = f
                changed = True
            elif f.kind == "task_failure" and f.task is not None:
                self._failing.setdefault(f.task, f.tick)
            elif f.robot is not None:
                on_robots.append(f)
        self.faults_due = self._next_due()
        if changed:
            self.hazard_version += 1
            rects = [f.rect for f in self.active.values() if f.rect is not None]
            self.dyn_blocked = rect_mask(rects, self.shape, self.cell_m)
            self.dyn_cells = frozenset(np.flatnonzero(self.dyn_blocked).tolist())
            self.blocking_version += 1
        return on_robots

    def _next_due(self) -> float:
        """The first tick at which a fault of the schedule starts or an active one ends (inf: none)."""
        due = [self._faults[self._fault_i].tick] if self._fault_i < len(self._faults) else []
        due += [f.tick + f.lifetime for f in self.active.values() if f.lifetime is not None]
        return min(due, default=math.inf)

    def outcome(self, task: str, tick: int) -> tuple[str, list[Grounding]]:
        """How `task`, finished at `tick`, turns out ("done" or "fail"), and the groundings that outcome reveals."""
        fail_tick = self._failing.get(task)
        failed = task in self._fails_in_truth or (fail_tick is not None and tick >= fail_tick)
        if fail_tick is not None and tick >= fail_tick:
            del self._failing[task]
        outcome = "fail" if failed else "done"
        return outcome, self._outcome_reveals.get((task, outcome), [])


def sum_cost(field: npt.NDArray[np.float64], cells: Sequence[Cell], cell_m: float) -> float:
    """sum field(x_k) ds_k over the path's segments (the start cell not charged)."""
    pts = list(cells)
    total = 0.0
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        total += float(field[by, bx]) * math.hypot(bx - ax, by - ay) * cell_m
    return total


def _active_at(f: Fault, tick: int) -> bool:
    if f.kind not in ("path_block", "hazard") or tick < f.tick:
        return False
    return f.lifetime is None or tick < f.tick + f.lifetime
