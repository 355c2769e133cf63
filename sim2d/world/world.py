"""The simulated world: a pymunk Space holding the static map and the robot bodies, stepped at fixed integer ticks.

Theory of operation. The static map (walls, racks, rocks) is static pymunk geometry; hidden obstacles, scheduled
path blocks and hazards are *sensor* shapes in a category robots never collide with, used only for sensing
queries; robots are kinematic circles (no robot-robot contact: shared space is governed at mission level) whose pose and
velocity are set at each segment start and integrated by the space step in between; the authoritative pose is the
world's own path integrator (reading 24 body poses back every tick would cost more than the whole step), and a
tick on which every body is at rest skips the space step (it would change nothing). A robot
follows a commanded cell path segment by segment: segment k (to the centre of cell x_k, length ds_k) takes
eta_r^T mu_T(x_k) ds_k seconds and drains eta_r^E mu_E(x_k) ds_k joules of the TRUE terrain, pro rata within a
tick and exactly at the segment's end, so a completed trip drains precisely the appendix E_trav with beta = 0 on
the truth (`true_trip_energy`). Before entering a cell the robot checks the true, current blocking (static hidden
obstacles, active path blocks and hazards) and stops with a `blocked` event if it cannot enter. Each tick every
robot senses within its sensor radius: hidden obstacles and path blocks (pymunk shape point queries), hazards
(reported when their active state differs from what that robot last saw) and the sites of ungrounded nodes; a
coarse bucket index keeps the per-tick work to the few nearby items not yet seen. Execution of a task progresses
by (sum of P_r) * dt work per tick until W_v; its energy eta_r^E e_v drains pro rata. Faults apply at their tick.

All state is floats updated in a fixed order from the scenario and the commands, so the same commands give
bit-identical trajectories and energy on a re-run from t0 (resuming a copied or pickled pymunk space drifts by
about 1e-9, and rebuilding one from positions and velocities drifts more, so replay re-runs from t0). A World can hold one robot (a robot peer's own body) or several. `blocking_version` counts the changes
of the dynamic blocking (path blocks and hazards coming and going), so callers can cache truth queries on it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Literal

import msgspec
import numpy as np
import numpy.typing as npt
import pymunk

from sim2d.errors import Sim2dError, UnknownRobot
from sim2d.forest import final_forest
from sim2d.planner import path_is_passable
from sim2d.scenario import Cell, Fault, Grounding, Point, Rect, Robot, Scenario, Task, cell_of, rect_mask, true_blocked

ObservationKind = Literal["obstacle", "path_block", "hazard", "hazard_cleared", "site", "outcome"]
EventKind = Literal[
    "arrived", "blocked", "task_done", "task_failed", "breakdown", "repaired", "energy_anomaly", "depleted"
]
BUCKET_M = 8.0
STATIC_CAT = 0b01
SENSOR_CAT = 0b10


class Observation(msgspec.Struct, frozen=True, kw_only=True):
    """Something a robot perceived: a hidden obstacle, a hazard (or its clearing), an ungrounded site within its
    sensor radius, or a task outcome that grounds a node. `grounding` carries the revealed truth."""

    tick: int
    robot: str
    kind: ObservationKind
    id: str
    rect: Rect | None = None
    pos: Point | None = None
    distance: float = 0.0
    grounding: Grounding | None = None


class Event(msgspec.Struct, frozen=True, kw_only=True):
    """A change in a robot's execution state."""

    tick: int
    robot: str
    kind: EventKind
    task: str | None = None
    cell: Cell | None = None
    outcome: str | None = None
    value: float = 0.0


class _Item(msgspec.Struct, kw_only=True):
    """A sensable thing: rect (obstacle/path_block/hazard) or point (site)."""

    kind: str
    id: str
    rect: Rect | None = None
    pos: Point | None = None
    shape: pymunk.Shape | None = None
    fault: Fault | None = None
    grounding: Grounding | None = None


class _Bot:
    """Mutable state of one simulated robot."""

    __slots__ = ("robot", "x", "y", "energy", "body", "moving", "path", "seg", "seg_t", "seg_e", "seg_te",
                 "seg_done_e", "sx", "sy", "ex", "ey", "task", "work_left", "exec_power", "exec_e", "down_until", "bucket",
                 "cands", "seen", "hazard_seen", "history", "sensed_at")

    def __init__(self, robot: Robot, body: pymunk.Body) -> None:
        self.robot = robot
        self.x, self.y = robot.start
        self.energy = robot.energy_capacity
        self.body = body
        self.moving = False  # whether body.velocity was last set nonzero
        self.path: list[Cell] = []
        self.seg = 0
        self.seg_t = 0.0  # time already spent on the current segment
        self.seg_e = 0.0  # total energy of the current segment
        self.seg_te = 0.0  # total time of the current segment
        self.seg_done_e = 0.0  # energy already drained on the current segment
        self.sx = self.sy = self.ex = self.ey = 0.0
        self.task: Task | None = None
        self.work_left = 0.0
        self.exec_power = 0.0
        self.exec_e = 0.0
        self.down_until: int | None = -1  # -1 = up; None = down for good
        self.bucket: tuple[int, int] = (-1, -1)
        self.cands: list[tuple[float, float, float, float, _Item]] = []
        self.seen: set[str] = set()
        self.hazard_seen: dict[str, bool] = {}
        self.history: list[tuple[int, float, float, float]] = []
        self.sensed_at: tuple[float, float, int] = (math.nan, math.nan, -1)


class World:
    """The simulation of `robot_ids` (default: all robots) in the scenario's true static map."""

    def __init__(self, scn: Scenario, robot_ids: Sequence[str] | None = None, record: bool = False) -> None:
        self.scn = scn
        self.tick = 0
        self.dt = scn.tick_s
        self.record = record
        self.cell_m = scn.cell_m
        self.shape = scn.grid_shape
        truth = scn.truth.terrain
        self.mu_e = truth.mu_e.copy()
        self.mu_t = truth.mu_t.copy()
        self._static_blocked = true_blocked(scn)
        self._dyn_blocked = np.zeros(self.shape, dtype=bool)
        self._dyn_cells: frozenset[int] = frozenset()  # flat indices of the cells _dyn_blocked marks
        self.blocking_version = 0  # incremented whenever the dynamic blocking (path blocks, hazards) changes
        self._disc: dict[float, tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = {}
        self._free_near: dict[tuple[float, int], tuple[int, ...]] = {}
        self.forest = final_forest(scn)
        self.space = pymunk.Space()
        self._build_static()
        ids = list(robot_ids) if robot_ids is not None else [r.id for r in scn.robots]
        self.bots: dict[str, _Bot] = {}
        for rid in sorted(ids):
            try:
                robot = scn.robot(rid)
            except KeyError:
                raise UnknownRobot(rid) from None
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = robot.start
            shape = pymunk.Circle(body, 0.4)
            shape.filter = pymunk.ShapeFilter(categories=0, mask=0)
            self.space.add(body, shape)
            self.bots[rid] = _Bot(robot, body)
        self._items = self._sensables()
        self._buckets = self._index(self._items)
        self._faults = sorted(scn.faults, key=lambda f: (f.tick, f.id))
        self._fault_i = 0
        self._faults_due: float = -math.inf  # the first tick at which _apply_faults may have anything to do
        self._failing: dict[str, int] = {}
        self._active: dict[str, Fault] = {}
        self._hazard_version = 0
        self._outcome_reveals: dict[tuple[str, str], list[Grounding]] = {}
        for g in scn.truth.groundings:
            if g.trigger == "outcome" and g.trigger_node is not None and g.outcome is not None:
                self._outcome_reveals.setdefault((g.trigger_node, g.outcome), []).append(g)
        self._fails_in_truth = {g.trigger_node for g in scn.truth.groundings if g.outcome == "fail"}

    # ---- construction -------------------------------------------------------------------------------------
    def _box(self, r: Rect, sensor: bool) -> pymunk.Shape:
        verts = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)]
        shape = pymunk.Poly(self.space.static_body, verts)
        shape.sensor = sensor
        shape.filter = pymunk.ShapeFilter(categories=SENSOR_CAT if sensor else STATIC_CAT)
        self.space.add(shape)
        return shape

    def _build_static(self) -> None:
        for o in self.scn.obstacles:
            self._box(o.rect, sensor=False)

    def _sensables(self) -> list[_Item]:
        items: list[_Item] = []
        for o in self.scn.truth.hidden_obstacles:
            items.append(_Item(kind="obstacle", id=o.id, rect=o.rect, shape=self._box(o.rect, sensor=True)))
        for f in self.scn.faults:
            if f.kind in ("path_block", "hazard") and f.rect is not None:
                items.append(_Item(kind=f.kind, id=f.id, rect=f.rect, shape=self._box(f.rect, sensor=True), fault=f))
        for g in self.scn.truth.groundings:
            if g.trigger == "sense" and g.site is not None:
                items.append(_Item(kind="site", id=g.node, pos=g.site, grounding=g))
        return items

    def _index(self, items: list[_Item]) -> dict[tuple[int, int], list[_Item]]:
        reach = max((b.robot.sensor_radius for b in self.bots.values()), default=0.0)
        out: dict[tuple[int, int], list[_Item]] = {}
        for it in items:
            if it.rect is not None:
                x0, y0, x1, y1 = it.rect.x0, it.rect.y0, it.rect.x1, it.rect.y1
            else:
                assert it.pos is not None
                x0 = x1 = it.pos[0]
                y0 = y1 = it.pos[1]
            for bx in range(int((x0 - reach) // BUCKET_M), int((x1 + reach) // BUCKET_M) + 1):
                for by in range(int((y0 - reach) // BUCKET_M), int((y1 + reach) // BUCKET_M) + 1):
                    out.setdefault((bx, by), []).append(it)
        return out

    # ---- commands -----------------------------------------------------------------------------------------
    def _bot(self, robot_id: str) -> _Bot:
        try:
            return self.bots[robot_id]
        except KeyError:
            raise UnknownRobot(robot_id) from None

    def drive(self, robot_id: str, cells: Sequence[Cell]) -> None:
        """Follow the cell path from the current position (first to the centre of cells[0])."""
        b = self._bot(robot_id)
        b.path = [(int(c[0]), int(c[1])) for c in cells]
        b.seg = -1
        b.task = None
        self._next_segment(b)

    def execute(self, robot_id: str, task_id: str, power: float | None = None) -> None:
        """Start executing a task at the current position; `power` is the coalition's sum of P_r (default own)."""
        b = self._bot(robot_id)
        task = self.forest.get(task_id)
        if task is None or task.kind != "executable":
            raise Sim2dError(f"{task_id!r} is not an executable node of this scenario")
        b.path = []
        _halt(b)
        b.task = task
        b.work_left = task.work
        b.exec_power = b.robot.power if power is None else float(power)
        b.exec_e = b.robot.eta_e * task.energy

    def stop(self, robot_id: str) -> None:
        """Stop driving and executing."""
        b = self._bot(robot_id)
        b.path = []
        b.task = None
        _halt(b)

    # ---- queries ------------------------------------------------------------------------------------------
    def pose(self, robot_id: str) -> Point:
        """Current position (m)."""
        b = self._bot(robot_id)
        return (b.x, b.y)

    def energy(self, robot_id: str) -> float:
        """Current energy (J)."""
        return self._bot(robot_id).energy

    def is_down(self, robot_id: str) -> bool:
        """True while a breakdown holds the robot."""
        return self._bot(robot_id).down_until != -1

    def history(self, robot_id: str) -> list[tuple[int, float, float, float]]:
        """(tick, x, y, energy) after each step, if the world records."""
        return list(self._bot(robot_id).history)

    def blocked_now(self) -> npt.NDArray[np.bool_]:
        """True blocking at the current tick: static truth plus active path blocks and hazards."""
        return self._static_blocked | self._dyn_blocked

    def path_passable(self, cells: Sequence[Cell], tick: int | None = None) -> bool:
        """Truth query: the path avoids every obstacle (known, hidden) and, at `tick` (default now), every active
        path block and hazard."""
        blocked = self._static_blocked if tick is None and not self._dyn_blocked.any() else self._blocked_at(tick)
        return path_is_passable(cells, blocked)

    def _blocked_at(self, tick: int | None) -> npt.NDArray[np.bool_]:
        if tick is None:
            return self.blocked_now()
        rects = [f.rect for f in self.scn.faults if f.rect is not None and _active_at(f, tick)]
        return self._static_blocked | rect_mask(rects, self.shape, self.cell_m)

    def true_trip_energy(self, robot_id: str, cells: Sequence[Cell]) -> float:
        """Truth query: eta_r^E * sum mu_E(x_k) ds_k over the path (start cell not charged)."""
        return self.scn.robot(robot_id).eta_e * _sum_cost(self.mu_e, cells, self.cell_m)

    def true_trip_time(self, robot_id: str, cells: Sequence[Cell]) -> float:
        """Truth query: eta_r^T * sum mu_T(x_k) ds_k seconds over the path."""
        return self.scn.robot(robot_id).eta_t * _sum_cost(self.mu_t, cells, self.cell_m)

    def terrain_patch(self, robot_id: str) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """(cy, cx) index arrays of the cells within the robot's sensor radius, for the caller to read truth from
        `scn.truth.terrain` into its belief."""
        b = self._bot(robot_id)
        r = b.robot.sensor_radius
        h, w = self.shape
        c = self.cell_m
        x0, x1 = max(0, int((b.x - r) // c)), min(w, int((b.x + r) // c) + 1)
        y0, y1 = max(0, int((b.y - r) // c)), min(h, int((b.y + r) // c) + 1)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        near = ((xx + 0.5) * c - b.x) ** 2 + ((yy + 0.5) * c - b.y) ** 2 <= r * r
        return yy[near].astype(np.int64), xx[near].astype(np.int64)

    def cell_index(self, robot_id: str) -> int:
        """Flat index (cy * width + cx) of the cell holding the robot (clamped to the grid)."""
        b = self._bot(robot_id)
        cx, cy = cell_of((b.x, b.y), self.shape, self.cell_m)
        return cy * self.shape[1] + cx

    def free_cells_near(self, robot_id: str) -> tuple[int, ...]:
        """Flat indices, ascending, of the cells truly free at the current tick (static truth, active path blocks
        and hazards) whose centre lies within the robot's sensor radius of the centre of the cell holding the robot.

        The disc is centred on the robot's cell centre, not on its exact pose (so the answer depends only on the
        cell and the dynamic blocking: callers may key on `(cell_index, blocking_version)`); a cell within the
        radius of the cell centre may thus lie up to half a cell diagonal further than the radius from the pose."""
        b = self._bot(robot_id)
        r = b.robot.sensor_radius
        here = self.cell_index(robot_id)
        key = (r, here)
        cells = self._free_near.get(key)
        if cells is None:
            cells = self._static_free_near(r, here)
            self._free_near[key] = cells
        dyn = self._dyn_cells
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
        free = ~self._static_blocked[ys, xs]
        return tuple(sorted((ys[free] * w + xs[free]).tolist()))

    # ---- stepping -----------------------------------------------------------------------------------------
    def run(self, ticks: int) -> list[Observation | Event]:
        """Step `ticks` times; all records in order."""
        out: list[Observation | Event] = []
        for _ in range(ticks):
            out.extend(self.step())
        return out

    def quiet_until(self, limit: int) -> int:
        """The last tick ≤ `limit` up to which stepping would change nothing but the tick and record nothing: every
        robot at rest (no path, no task, not due back from a breakdown, energy left) with its last sensing still
        current, and no fault starting or ending. `self.tick` when the next step may matter."""
        if self.record or limit <= self.tick:
            return self.tick
        last = min(limit, self._faults_due - 1) if self._faults_due != math.inf else limit
        for b in self.bots.values():
            if b.down_until is None:
                continue  # down for good: step skips it
            if b.down_until != -1:
                last = min(last, b.down_until - 1)
                continue
            if b.path or b.task is not None or b.energy <= 0.0 or b.sensed_at != (b.x, b.y, self._hazard_version):
                return self.tick
        return max(self.tick, int(last))

    def skip_to(self, tick: int) -> None:
        """Jump to `tick` without stepping; only valid up to `quiet_until` (which is what makes it exact)."""
        if tick > self.quiet_until(tick):
            raise ValueError(f"cannot skip to tick {tick}: something happens before it")
        self.tick = tick

    def step(self) -> list[Observation | Event]:
        """Advance one tick: apply due faults, move/execute every robot, sense. Returns the records."""
        out: list[Observation | Event] = []
        tick = self.tick + 1
        self._apply_faults(tick, out)
        dt = self.dt
        for rid, b in self.bots.items():
            if b.down_until != -1:
                if b.down_until is not None and tick >= b.down_until:
                    b.down_until = -1
                    out.append(Event(tick=tick, robot=rid, kind="repaired"))
                else:
                    continue
            if b.path:
                self._advance(b, tick, dt, out)
            elif b.task is not None:
                self._work(b, tick, dt, out)
            self._sense(b, tick, out)
            if b.energy <= 0.0 and b.down_until == -1:
                b.down_until = None
                b.path = []
                b.task = None
                out.append(Event(tick=tick, robot=rid, kind="depleted"))
            if self.record:
                b.history.append((tick, b.x, b.y, b.energy))
        if any(b.moving for b in self.bots.values()):
            # only kinematic robot bodies move in this space, so a step with all of them at rest changes nothing
            self.space.step(dt)
        self.tick = tick
        return out

    def _next_segment(self, b: _Bot) -> None:
        b.seg += 1
        b.body.position = (b.x, b.y)
        if b.seg >= len(b.path):
            b.path = []
            _halt(b)
            return
        cx, cy = b.path[b.seg]
        c = self.cell_m
        b.sx, b.sy = b.x, b.y
        b.ex, b.ey = (cx + 0.5) * c, (cy + 0.5) * c
        ds = math.hypot(b.ex - b.sx, b.ey - b.sy)
        b.seg_e = b.robot.eta_e * float(self.mu_e[cy, cx]) * ds
        b.seg_te = b.robot.eta_t * float(self.mu_t[cy, cx]) * ds
        b.seg_t = 0.0
        b.seg_done_e = 0.0
        if b.seg_te > 0.0:
            v = ((b.ex - b.sx) / b.seg_te, (b.ey - b.sy) / b.seg_te)
            b.body.velocity = v
            b.moving = v != (0.0, 0.0)

    def _advance(self, b: _Bot, tick: int, dt: float, out: list[Observation | Event]) -> None:
        budget = dt
        blocked = self._static_blocked
        dyn = self._dyn_blocked
        while budget > 0.0 and b.path:
            cx, cy = b.path[b.seg]
            if b.seg_t == 0.0 and (blocked[cy, cx] or dyn[cy, cx]) and b.seg_te > 0.0:
                b.path = []
                _halt(b)
                out.append(Event(tick=tick, robot=b.robot.id, kind="blocked", cell=(cx, cy)))
                return
            left = b.seg_te - b.seg_t
            if left <= budget:
                budget -= left
                b.energy -= b.seg_e - b.seg_done_e
                b.x, b.y = b.ex, b.ey
                self._next_segment(b)
                if not b.path:
                    out.append(Event(tick=tick, robot=b.robot.id, kind="arrived", cell=(cx, cy)))
            else:
                b.seg_t += budget
                f = b.seg_t / b.seg_te
                e = b.seg_e * f
                b.energy -= e - b.seg_done_e
                b.seg_done_e = e
                b.x = b.sx + (b.ex - b.sx) * f
                b.y = b.sy + (b.ey - b.sy) * f
                budget = 0.0

    def _work(self, b: _Bot, tick: int, dt: float, out: list[Observation | Event]) -> None:
        task = b.task
        assert task is not None
        done = min(b.work_left, b.exec_power * dt)
        if task.work > 0.0:
            b.energy -= b.exec_e * done / task.work
        b.work_left -= done
        if b.work_left > 1e-12:
            return
        b.task = None
        fail_tick = self._failing.get(task.id)
        failed = task.id in self._fails_in_truth or (fail_tick is not None and tick >= fail_tick)
        if fail_tick is not None and tick >= fail_tick:
            del self._failing[task.id]
        outcome = "fail" if failed else "done"
        out.append(Event(tick=tick, robot=b.robot.id, kind="task_failed" if failed else "task_done", task=task.id,
                         outcome=outcome))
        for g in self._outcome_reveals.get((task.id, outcome), []):
            out.append(Observation(tick=tick, robot=b.robot.id, kind="outcome", id=g.node, grounding=g))

    def _sense(self, b: _Bot, tick: int, out: list[Observation | Event]) -> None:
        here = (b.x, b.y, self._hazard_version)
        if here == b.sensed_at:
            return  # nothing moved and no hazard changed: the same query would return the same answer
        b.sensed_at = here
        key = (int(b.x // BUCKET_M), int(b.y // BUCKET_M))
        if key != b.bucket:
            b.bucket = key
            b.cands = self._candidates(b, key)
        if not b.cands:
            return
        x, y = b.x, b.y
        r2 = b.robot.sensor_radius * b.robot.sensor_radius
        found: list[_Item] | None = None
        for x0, y0, x1, y1, it in b.cands:
            dx = x0 - x if x < x0 else (x - x1 if x > x1 else 0.0)
            dy = y0 - y if y < y0 else (y - y1 if y > y1 else 0.0)
            if dx * dx + dy * dy <= r2:
                if found is None:
                    found = []
                found.append(it)
        if found is not None:
            for it in found:
                self._perceive(b, it, tick, out)

    def _candidates(self, b: _Bot, key: tuple[int, int]) -> list[tuple[float, float, float, float, _Item]]:
        r = b.robot.sensor_radius
        bx0, by0 = key[0] * BUCKET_M - r, key[1] * BUCKET_M - r
        bx1, by1 = bx0 + BUCKET_M + 2 * r, by0 + BUCKET_M + 2 * r
        out: list[tuple[float, float, float, float, _Item]] = []
        for it in self._buckets.get(key, ()):
            if it.id in b.seen:
                continue
            if it.rect is not None:
                x0, y0, x1, y1 = it.rect.x0, it.rect.y0, it.rect.x1, it.rect.y1
            else:
                assert it.pos is not None
                x0 = x1 = it.pos[0]
                y0 = y1 = it.pos[1]
            if x1 >= bx0 and x0 <= bx1 and y1 >= by0 and y0 <= by1:
                out.append((x0, y0, x1, y1, it))
        return out

    def _perceive(self, b: _Bot, it: _Item, tick: int, out: list[Observation | Event]) -> None:
        rid = b.robot.id
        p = (b.x, b.y)
        if it.kind == "site":
            assert it.pos is not None
            b.seen.add(it.id)
            b.cands = [c for c in b.cands if c[4] is not it]
            out.append(Observation(tick=tick, robot=rid, kind="site", id=it.id, pos=it.pos,
                                   distance=math.hypot(it.pos[0] - p[0], it.pos[1] - p[1]), grounding=it.grounding))
            return
        assert it.shape is not None
        if it.fault is not None and b.hazard_seen.get(it.id, False) == (it.id in self._active):
            return  # a fault this robot already sees as it is: nothing to report, so no query needed
        d = max(0.0, it.shape.point_query(p).distance)
        if d > b.robot.sensor_radius:
            return
        if it.fault is None:
            b.seen.add(it.id)
            b.cands = [c for c in b.cands if c[4] is not it]
            out.append(Observation(tick=tick, robot=rid, kind="obstacle", id=it.id, rect=it.rect, distance=d))
            return
        active = it.id in self._active
        if b.hazard_seen.get(it.id, False) != active:
            if active or it.id in b.hazard_seen:
                kind: ObservationKind = "hazard_cleared" if not active else (
                    "hazard" if it.kind == "hazard" else "path_block")
                out.append(Observation(tick=tick, robot=rid, kind=kind, id=it.id, rect=it.rect, distance=d))
            b.hazard_seen[it.id] = active

    def _apply_faults(self, tick: int, out: list[Observation | Event]) -> None:
        if tick < self._faults_due:
            return  # no scheduled fault starts and no active one expires before `_faults_due`
        changed = False
        for fid in [f for f, fault in self._active.items() if fault.lifetime is not None
                    and tick >= fault.tick + fault.lifetime]:
            del self._active[fid]
            changed = True
        while self._fault_i < len(self._faults) and self._faults[self._fault_i].tick <= tick:
            f = self._faults[self._fault_i]
            self._fault_i += 1
            if f.kind in ("path_block", "hazard"):
                self._active[f.id] = f
                changed = True
            elif f.kind == "task_failure" and f.task is not None:
                self._failing.setdefault(f.task, f.tick)
            elif f.robot is not None and f.robot in self.bots:
                b = self.bots[f.robot]
                if f.kind == "breakdown":
                    b.down_until = None if f.lifetime is None else tick + f.lifetime
                    b.path = []
                    b.task = None
                    _halt(b)
                    out.append(Event(tick=tick, robot=f.robot, kind="breakdown", value=float(f.lifetime or -1)))
                elif f.kind == "energy_anomaly":
                    loss = f.magnitude * b.robot.energy_capacity
                    b.energy -= loss
                    out.append(Event(tick=tick, robot=f.robot, kind="energy_anomaly", value=loss))
        due = [self._faults[self._fault_i].tick] if self._fault_i < len(self._faults) else []
        due += [f.tick + f.lifetime for f in self._active.values() if f.lifetime is not None]
        self._faults_due = min(due, default=math.inf)
        if changed:
            self._hazard_version += 1
            rects = [f.rect for f in self._active.values() if f.rect is not None]
            self._dyn_blocked = rect_mask(rects, self.shape, self.cell_m)
            self._dyn_cells = frozenset(np.flatnonzero(self._dyn_blocked).tolist())
            self.blocking_version += 1


def _halt(b: _Bot) -> None:
    b.body.velocity = (0.0, 0.0)
    b.moving = False


def _active_at(f: Fault, tick: int) -> bool:
    if f.kind not in ("path_block", "hazard") or tick < f.tick:
        return False
    return f.lifetime is None or tick < f.tick + f.lifetime


def _sum_cost(field: npt.NDArray[np.float64], cells: Sequence[Cell] | Iterable[Cell], cell_m: float) -> float:
    pts = list(cells)
    total = 0.0
    for (ax, ay), (bx, by) in zip(pts, pts[1:], strict=False):
        total += float(field[by, bx]) * math.hypot(bx - ax, by - ay) * cell_m
    return total
