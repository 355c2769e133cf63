"""The simulated world: the scenario's truth, the robot bodies that move through it and what they sense, stepped
at fixed integer ticks.

Theory of operation. Each tick applies the faults due (`truth`), then moves or works every robot that is up
(`bodies`), then lets it sense (`sensing`); a robot that runs out of energy is down for good. A tick on which
every body is at rest skips the pymunk space step (it would change nothing), and `quiet_until` / `skip_to` jump
over ticks on which nothing would happen at all. A World can hold one robot (a robot peer's own body) or several.

All state is floats updated in a fixed order from the scenario and the commands, so the same commands give
bit-identical trajectories and energy on a re-run from t0 (resuming a copied or pickled pymunk space drifts by
about 1e-9, and rebuilding one from positions and velocities drifts more, so replay re-runs from t0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pymunk

from sim2d.errors import Sim2dError, UnknownRobot
from sim2d.forest import final_forest
from sim2d.scenario import Cell, Fault, Point, Scenario, cell_of
from sim2d.world.bodies import Bot, Motion, box, halt, kinematic_bot, work
from sim2d.world.records import Event, Observation, Record
from sim2d.world.sensing import Senses, index, sensables, sense
from sim2d.world.truth import Truth, sum_cost


class World:
    """The simulation of `robot_ids` (default: all robots) in the scenario's true static map."""

    def __init__(self, scn: Scenario, robot_ids: Sequence[str] | None = None, record: bool = False) -> None:
        self.scn = scn
        self.tick = 0
        self.dt = scn.tick_s
        self.record = record
        self.cell_m = scn.cell_m
        self.shape = scn.grid_shape
        terrain = scn.truth.terrain
        self.motion = Motion(terrain.mu_e.copy(), terrain.mu_t.copy(), scn.cell_m)
        self.truth = Truth(scn)
        self.forest = final_forest(scn)
        self.space = pymunk.Space()
        for o in scn.obstacles:
            box(self.space, o.rect, sensor=False)
        ids = list(robot_ids) if robot_ids is not None else [r.id for r in scn.robots]
        self.bots: dict[str, Bot] = {}
        self._senses: dict[str, Senses] = {}
        for rid in sorted(ids):
            try:
                robot = scn.robot(rid)
            except KeyError:
                raise UnknownRobot(rid) from None
            self.bots[rid] = kinematic_bot(self.space, robot)
            self._senses[rid] = Senses()
        reach = max((b.robot.sensor_radius for b in self.bots.values()), default=0.0)
        self._buckets = index(sensables(scn, self.space), reach)

    @property
    def blocking_version(self) -> int:
        """Count of the changes of the dynamic blocking (path blocks and hazards coming and going)."""
        return self.truth.blocking_version

    # ---- commands -----------------------------------------------------------------------------------------
    def _bot(self, robot_id: str) -> Bot:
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
        self.motion.next_segment(b)

    def execute(self, robot_id: str, task_id: str, power: float | None = None) -> None:
        """Start executing a task at the current position; `power` is the coalition's sum of P_r (default own)."""
        b = self._bot(robot_id)
        task = self.forest.get(task_id)
        if task is None or task.kind != "executable":
            raise Sim2dError(f"{task_id!r} is not an executable node of this scenario")
        b.path = []
        halt(b)
        b.task = task
        b.work_left = task.work
        b.exec_power = b.robot.power if power is None else float(power)
        b.exec_e = b.robot.eta_e * task.energy

    def stop(self, robot_id: str) -> None:
        """Stop driving and executing."""
        b = self._bot(robot_id)
        b.path = []
        b.task = None
        halt(b)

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
        return self.truth.blocked_now()

    def path_passable(self, cells: Sequence[Cell], tick: int | None = None) -> bool:
        """Truth query: the path avoids every obstacle (known, hidden) and, at `tick` (default now), every active
        path block and hazard."""
        return self.truth.path_passable(cells, tick)

    def true_trip_energy(self, robot_id: str, cells: Sequence[Cell]) -> float:
        """Truth query: eta_r^E * sum mu_E(x_k) ds_k over the path (start cell not charged)."""
        return self.scn.robot(robot_id).eta_e * sum_cost(self.motion.mu_e, cells, self.cell_m)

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
        return self.truth.free_near(self._bot(robot_id).robot.sensor_radius, self.cell_index(robot_id))

    # ---- stepping -----------------------------------------------------------------------------------------
    def run(self, ticks: int) -> list[Record]:
        """Step `ticks` times; all records in order."""
        out: list[Record] = []
        for _ in range(ticks):
            out.extend(self.step())
        return out

    def quiet_until(self, limit: int) -> int:
        """The last tick ≤ `limit` up to which stepping would change nothing but the tick and record nothing: every
        robot at rest (no path, no task, not due back from a breakdown, energy left) with its last sensing still
        current, and no fault starting or ending. `self.tick` when the next step may matter."""
        if self.record or limit <= self.tick:
            return self.tick
        due = self.truth.faults_due
        last = min(limit, due - 1) if due != math.inf else limit
        version = self.truth.hazard_version
        for rid, b in self.bots.items():
            if b.down_until is None:
                continue  # down for good: step skips it
            if b.down_until != -1:
                last = min(last, b.down_until - 1)
                continue
            if b.path or b.task is not None or b.energy <= 0.0 or self._senses[rid].sensed_at != (b.x, b.y, version):
                return self.tick
        return max(self.tick, int(last))

    def skip_to(self, tick: int) -> None:
        """Jump to `tick` without stepping; only valid up to `quiet_until` (which is what makes it exact)."""
        if tick > self.quiet_until(tick):
            raise ValueError(f"cannot skip to tick {tick}: something happens before it")
        self.tick = tick

    def step(self) -> list[Record]:
        """Advance one tick: apply due faults, move/execute every robot, sense. Returns the records."""
        out: list[Record] = []
        tick = self.tick + 1
        for f in self.truth.apply_faults(tick):
            self._strike(f, tick, out)
        dt = self.dt
        truth = self.truth
        for rid, b in self.bots.items():
            if b.down_until != -1:
                if b.down_until is not None and tick >= b.down_until:
                    b.down_until = -1
                    out.append(Event(tick=tick, robot=rid, kind="repaired"))
                else:
                    continue
            if b.path:
                self.motion.advance(b, tick, dt, truth.static_blocked, truth.dyn_blocked, out)
            elif b.task is not None:
                self._work(b, tick, dt, out)
            sense(b, self._senses[rid], tick, self._buckets, truth.active, truth.hazard_version, out)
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

    def _work(self, b: Bot, tick: int, dt: float, out: list[Record]) -> None:
        task = work(b, dt)
        if task is None:
            return
        outcome, reveals = self.truth.outcome(task.id, tick)
        failed = outcome == "fail"
        out.append(Event(tick=tick, robot=b.robot.id, kind="task_failed" if failed else "task_done", task=task.id,
                         outcome=outcome))
        for g in reveals:
            out.append(Observation(tick=tick, robot=b.robot.id, kind="outcome", id=g.node, grounding=g))

    def _strike(self, f: Fault, tick: int, out: list[Record]) -> None:
        if f.robot is None or f.robot not in self.bots:
            return
        b = self.bots[f.robot]
        if f.kind == "breakdown":
            b.down_until = None if f.lifetime is None else tick + f.lifetime
            b.path = []
            b.task = None
            halt(b)
            out.append(Event(tick=tick, robot=f.robot, kind="breakdown", value=float(f.lifetime or -1)))
        elif f.kind == "energy_anomaly":
            loss = f.magnitude * b.robot.energy_capacity
            b.energy -= loss
            out.append(Event(tick=tick, robot=f.robot, kind="energy_anomaly", value=loss))
