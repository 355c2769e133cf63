"""The physical side of the world: a pymunk Space holding the static map and one kinematic body per robot, and the
rule by which a body follows its commanded cell path over the true terrain.

The static map (walls, racks, rocks) is static pymunk geometry; hidden obstacles, scheduled path blocks and
hazards are *sensor* shapes in a category robots never collide with (`box(..., sensor=True)`), used only for
sensing queries. Robots are kinematic circles (no robot-robot contact: shared space is governed at mission level)
whose pose and velocity are set at each segment start and integrated by the space step in between; the
authoritative pose is the world's own path integrator (reading every body's pose back every tick would cost more
than the whole step). Segment k (to the centre of cell x_k, length ds_k) takes eta_r^T mu_T(x_k) ds_k seconds and
drains eta_r^E mu_E(x_k) ds_k joules of the TRUE terrain, pro rata within a tick and exactly at the segment's end,
so a completed trip drains precisely the appendix E_trav with beta = 0 on the truth. Before entering a cell the
robot checks the true, current blocking and stops with a `blocked` event if it cannot enter. Execution of a task
progresses by (sum of P_r) * dt work per tick until W_v; its energy eta_r^E e_v drains pro rata.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pymunk

from sim2d.scenario import ROBOT_RADIUS_M, Cell, Rect, Robot, Task
from sim2d.world.records import Event, Record

STATIC_CAT = 0b01
SENSOR_CAT = 0b10


class Bot:
    """Mutable physical state of one simulated robot: pose, energy, path segment, task in progress."""

    __slots__ = (
        "body",
        "down_until",
        "energy",
        "ex",
        "exec_e",
        "exec_power",
        "ey",
        "history",
        "moving",
        "path",
        "robot",
        "seg",
        "seg_done_e",
        "seg_e",
        "seg_t",
        "seg_te",
        "sx",
        "sy",
        "task",
        "work_left",
        "x",
        "y",
    )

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
        self.history: list[tuple[int, float, float, float]] = []


def box(space: pymunk.Space, r: Rect, sensor: bool) -> pymunk.Shape:
    """Add the rectangle to the space as static geometry, or as a sensor shape robots never collide with."""
    verts = [(r.x0, r.y0), (r.x1, r.y0), (r.x1, r.y1), (r.x0, r.y1)]
    shape = pymunk.Poly(space.static_body, verts)
    shape.sensor = sensor
    shape.filter = pymunk.ShapeFilter(categories=SENSOR_CAT if sensor else STATIC_CAT)
    space.add(shape)
    return shape


def kinematic_bot(space: pymunk.Space, robot: Robot) -> Bot:
    """Add the robot's kinematic circle (colliding with nothing) to the space; its state at the start pose."""
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position = robot.start
    shape = pymunk.Circle(body, ROBOT_RADIUS_M)
    shape.filter = pymunk.ShapeFilter(categories=0, mask=0)
    space.add(body, shape)
    return Bot(robot, body)


def halt(b: Bot) -> None:
    """Bring the body to rest."""
    b.body.velocity = (0.0, 0.0)
    b.moving = False


def work(b: Bot, dt: float) -> Task | None:
    """Progress the bot's task by one tick of work, draining its energy pro rata; the task if it is now finished."""
    task = b.task
    assert task is not None
    done = min(b.work_left, b.exec_power * dt)
    if task.work > 0.0:
        b.energy -= b.exec_e * done / task.work
    b.work_left -= done
    if b.work_left > 1e-12:
        return None
    b.task = None
    return task


class Motion:
    """The true terrain a body drives over: per-segment time and energy from mu_T, mu_E and the cell size."""

    def __init__(self, mu_e: npt.NDArray[np.float64], mu_t: npt.NDArray[np.float64], cell_m: float) -> None:
        self.mu_e = mu_e
        self.mu_t = mu_t
        self.cell_m = cell_m

    def next_segment(self, b: Bot) -> None:
        """Start the bot's next path segment (or end the path), setting its body's velocity."""
        b.seg += 1
        b.body.position = (b.x, b.y)
        if b.seg >= len(b.path):
            b.path = []
            halt(b)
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

    def advance(self, b: Bot, tick: int, dt: float, blocked: npt.NDArray[np.bool_], dyn: npt.NDArray[np.bool_],
                out: list[Record]) -> None:
        """Drive the bot `dt` seconds along its path, stopping before a cell `blocked` or `dyn` marks."""
        budget = dt
        while budget > 0.0 and b.path:
            cx, cy = b.path[b.seg]
            if b.seg_t == 0.0 and (blocked[cy, cx] or dyn[cy, cx]) and b.seg_te > 0.0:
                b.path = []
                halt(b)
                out.append(Event(tick=tick, robot=b.robot.id, kind="blocked", cell=(cx, cy)))
                return
            left = b.seg_te - b.seg_t
            if left <= budget:
                budget -= left
                b.energy -= b.seg_e - b.seg_done_e
                b.x, b.y = b.ex, b.ey
                self.next_segment(b)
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
