"""The scenario specification: frozen msgspec Structs, split into what the governor may know and what only the
world (and an auditor) may read.

Why this shape: a scenario is regenerated from `(name, seed, stress)` by a pure generator, and its canonical JSON
encoding (`encode`) is deterministic, so every field is a plain value (strings, numbers, tuples) or a grid: a
read-only float64 numpy array `[cy, cx]` (`frozen_grid`), encoded as its height, width and little-endian
bytes. There is no grid struct here: the one `Grid` is the governor's wire record (governor.model), and sim2d,
which imports nothing of the project, keeps plain arrays; a scenario's grids become wire Grids once, in the
mission declaration (peers.convert.declare, through governor.model.grid_from_array). Everything under `Scenario.truth` is hidden from the governor: the true
terrain, hidden obstacles, and the groundings that reveal the true attributes of ungrounded nodes (and the hidden
descendants some of them expand into). `Scenario.prior` is the sparse belief the governor starts with.

Conventions: positions are metres `(x, y)`; a cell is `(cx, cy) = (floor(x / cell_m), floor(y / cell_m))` (`cell_of`,
clamped to the map: a body or a sample point is on the map by construction, and one at its edge rounding out belongs
to the edge cell);
numpy grids are indexed `[cy, cx]`; time is integer ticks of `tick_s` seconds. Energy is in joules, work `W_v` in
work units, power `P_r` in work units per second (so tau_v^C = W_v / sum P_r seconds). The execution energy of
task v on robot r is `e_v^(r) = eta_r^E * e_v` (see `execution_energy`).
"""

from __future__ import annotations

from typing import Literal

import base64

import msgspec
import numpy as np
import numpy.typing as npt

FloatGrid = npt.NDArray[np.float64]
Point = tuple[float, float]
Cell = tuple[int, int]

NodeKind = Literal["composite", "executable"]
Trigger = Literal["sense", "outcome"]
FaultKind = Literal["breakdown", "energy_anomaly", "task_failure", "path_block", "hazard"]


def frozen_grid(values: npt.ArrayLike) -> FloatGrid:
    """A read-only float64 copy of a 2-D array (ValueError if it is not 2-D)."""
    arr = np.array(values, dtype=np.float64, order="C")
    if arr.ndim != 2:
        raise ValueError("a grid must be 2-D")
    arr.setflags(write=False)
    return arr


class Terrain(msgspec.Struct, frozen=True, kw_only=True):
    """Travel cost fields of the appendix model: energy per metre (mu_E, sigma_E, J/m) and time per metre
    (mu_T, sigma_T, s/m)."""

    mu_e: FloatGrid
    sigma_e: FloatGrid
    mu_t: FloatGrid
    sigma_t: FloatGrid


class Rect(msgspec.Struct, frozen=True, kw_only=True):
    """Axis-aligned rectangle in metres, `[x0, x1) x [y0, y1)`."""

    x0: float
    y0: float
    x1: float
    y1: float

    def center(self) -> Point:
        """Centre point."""
        return ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)


class Obstacle(msgspec.Struct, frozen=True, kw_only=True):
    """An impassable rectangle (a wall, rack, machine, rock field...)."""

    id: str
    kind: str
    rect: Rect


class Zone(msgspec.Struct, frozen=True, kw_only=True):
    """A named region: workstation, lane, storage, dock, charging, resource depot, construction site, survey..."""

    id: str
    kind: str
    rect: Rect
    resource: str | None = None


class Station(msgspec.Struct, frozen=True, kw_only=True):
    """A point of interest robots drive to (charger, dock, workstation access point)."""

    id: str
    kind: str
    pos: Point


ROBOT_RADIUS_M = 0.4  # every robot's body is a circle of this radius (the world's pymunk shape, the views' footprint)


class Robot(msgspec.Struct, frozen=True, kw_only=True):
    """A robot: capabilities kappa_r, power P_r, energy capacity and reserve, efficiencies eta_r^E / eta_r^T
    (multipliers on the terrain cost: higher means more energy / slower), sensor radius, start pose."""

    id: str
    kind: str
    capabilities: tuple[str, ...]
    power: float
    energy_capacity: float
    energy_reserve: float
    eta_e: float
    eta_t: float
    sensor_radius: float
    start: Point
    heading: float = 0.0


class Task(msgspec.Struct, frozen=True, kw_only=True):
    """A forest node. Executable nodes carry theta_v = <x_v, kappa_v, W_v, e_v, rho_v>; composite nodes group
    children (`parent` points up, None for a root). A predecessor that is composite means its whole subtree.
    For an ungrounded node (`grounded_at_start=False`) the attributes here are the prior estimate; the truth lives
    in the `Grounding` with the same node id."""

    id: str
    tree: str
    parent: str | None
    kind: NodeKind
    label: str = ""
    preds: tuple[str, ...] = ()
    capabilities: tuple[str, ...] = ()
    work: float = 0.0
    energy: float = 0.0
    resources: tuple[str, ...] = ()
    zone: str | None = None
    site: Point | None = None
    earliest: int | None = None
    deadline: int | None = None
    candidates: tuple[str, ...] = ()
    grounded_at_start: bool = True


class Grounding(msgspec.Struct, frozen=True, kw_only=True):
    """The hidden truth of a delayed-grounding node. Revealed when a robot senses `site` within its sensor radius
    (`trigger="sense"`) or when `trigger_node` finishes with `outcome` (`trigger="outcome"`, e.g. an inspection
    that fails reveals rework). `attrs` replaces the node (it may turn out composite); `children` are hidden nodes
    that appear with it; `add_preds` are `(node, pred)` precedence edges that appear with it."""

    node: str
    trigger: Trigger
    site: Point | None = None
    trigger_node: str | None = None
    outcome: str | None = None
    attrs: Task | None = None
    children: tuple[Task, ...] = ()
    add_preds: tuple[tuple[str, str], ...] = ()


class Fault(msgspec.Struct, frozen=True, kw_only=True):
    """A scheduled disturbance at integer `tick`.

    breakdown: `robot` stops for `lifetime` ticks (None: for good). energy_anomaly: `robot` loses `magnitude` x its energy capacity.
    task_failure: the first execution of `task` that finishes at or after `tick` fails. path_block: `rect` becomes
    an obstacle from `tick` on. hazard: `rect` is dangerous (impassable) during `[tick, tick + lifetime)` — the
    source of scene-temporary constraints."""

    id: str
    kind: FaultKind
    tick: int
    robot: str | None = None
    task: str | None = None
    rect: Rect | None = None
    lifetime: int | None = None
    magnitude: float = 0.0


class Truth(msgspec.Struct, frozen=True, kw_only=True):
    """What only the world and the auditor may read."""

    terrain: Terrain
    hidden_obstacles: tuple[Obstacle, ...]
    groundings: tuple[Grounding, ...]


class Scenario(msgspec.Struct, frozen=True, kw_only=True):
    """A complete, regenerable benchmark instance. Everything outside `truth` is the governor's starting knowledge."""

    name: str
    seed: int
    stress: float
    tick_s: float
    width_m: float
    height_m: float
    cell_m: float
    robots: tuple[Robot, ...]
    tasks: tuple[Task, ...]
    trees: tuple[str, ...]
    resources: tuple[str, ...]
    zones: tuple[Zone, ...]
    stations: tuple[Station, ...]
    obstacles: tuple[Obstacle, ...]
    prior: Terrain
    surveyed: FloatGrid  # 1.0 where the passability is known at the start
    faults: tuple[Fault, ...]
    truth: Truth

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(height, width) in cells."""
        h, w = self.prior.mu_e.shape
        return (int(h), int(w))

    def robot(self, robot_id: str) -> Robot:
        """The robot with this id (KeyError if absent)."""
        for r in self.robots:
            if r.id == robot_id:
                return r
        raise KeyError(robot_id)


def _encode_grid(obj: object) -> object:
    if isinstance(obj, np.ndarray) and obj.ndim == 2:
        return {"height": int(obj.shape[0]), "width": int(obj.shape[1]), "data": obj.astype("<f8").tobytes()}
    raise NotImplementedError(f"{type(obj).__name__} is not part of a scenario")


def _decode_grid(kind: type, obj: object) -> object:
    if not (isinstance(obj, dict) and set(obj) == {"height", "width", "data"}):
        raise ValueError(f"a grid is {{height, width, data}}, not {obj!r:.40}")
    data = base64.b64decode(obj["data"], validate=True)
    return frozen_grid(np.frombuffer(data, dtype="<f8").reshape(int(obj["height"]), int(obj["width"])))


_ENCODER = msgspec.json.Encoder(order="deterministic", enc_hook=_encode_grid)


def encode(scn: Scenario) -> bytes:
    """Canonical JSON bytes of a scenario (deterministic key order; a grid as its height, width and bytes)."""
    return _ENCODER.encode(scn)


def decode(data: bytes) -> Scenario:
    """Inverse of `encode`."""
    return msgspec.json.decode(data, type=Scenario, dec_hook=_decode_grid)


def execution_energy(task: Task, robot: Robot) -> float:
    """e_v^(r) = eta_r^E * e_v."""
    return robot.eta_e * task.energy


def cell_of(p: Point, shape: tuple[int, int], cell_m: float) -> Cell:
    """The cell `(cx, cy)` holding a point, clamped to a grid of `shape` (height, width)."""
    h, w = shape
    return (min(w - 1, max(0, int(p[0] // cell_m))), min(h - 1, max(0, int(p[1] // cell_m))))


def rect_mask(rects: list[Rect] | tuple[Rect, ...], shape: tuple[int, int], cell_m: float) -> npt.NDArray[np.bool_]:
    """Cells whose centre lies inside any of the rectangles."""
    h, w = shape
    mask = np.zeros((h, w), dtype=bool)
    for r in rects:
        x0 = max(0, int(np.ceil(r.x0 / cell_m - 0.5)))
        x1 = min(w, int(np.ceil(r.x1 / cell_m - 0.5)))
        y0 = max(0, int(np.ceil(r.y0 / cell_m - 0.5)))
        y1 = min(h, int(np.ceil(r.y1 / cell_m - 0.5)))
        if x1 > x0 and y1 > y0:
            mask[y0:y1, x0:x1] = True
    return mask


def known_blocked(scn: Scenario) -> npt.NDArray[np.bool_]:
    """Cells blocked by the obstacles the governor knows at the start."""
    return rect_mask([o.rect for o in scn.obstacles], scn.grid_shape, scn.cell_m)


def true_blocked(scn: Scenario) -> npt.NDArray[np.bool_]:
    """Cells blocked by known and hidden obstacles (static truth, before any scheduled path_block / hazard)."""
    rects = [o.rect for o in scn.obstacles] + [o.rect for o in scn.truth.hidden_obstacles]
    return rect_mask(rects, scn.grid_shape, scn.cell_m)
