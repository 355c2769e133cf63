"""The warehouse scenario: a robotic fulfilment floor whose size follows its robot count N (10..500, default 100).

Layout (1 m cells): rack columns side by side, each a stack of one-metre rack rows with a two-metre pick aisle
below every row and four-metre cross aisles between columns (a few pillars stand in them); above each column a
tote-induct station, below it two drop (pack-out) stations, then the robots' parking rows and, on the south wall,
two charging docks per column; receiving docks on the west wall. Induct, drop and receiving stations are
non-shareable resources. A few hidden pallets lie in the pick aisles (each blocks one of an aisle's two cells).

Fleet: N robots in teams, one team per rack column (robot k is in team k mod T), kinds cycling amr, amr, amr,
lifter, tugger within a team: amr carries, a lifter carries and lifts (high shelves, stowing pallets), a tugger
carries and tows (carts, pallets from receiving). A task's candidates are the capable robots of the team of its
column, so a node names about N / T robots, not N.

Forest: eight order waves (one tree each, orders grouped by arrival time) and a replenishment tree. Order i is a
composite with a `tote` leaf (take a tote at its column's induct station; `earliest` = the order's arrival tick),
1 to 4 `pick` leaves at rack faces of its column (after the tote) and a `drop` leaf at a drop station of its column
(after every pick; a cart to tow with three picks or more). Delayed grounding: when the order arrives its tote is
released and the order's stock is allocated, so every pick is declared ungrounded — at the centre of its rack
row's aisle with nominal work and energy — and grounded by its tote finishing (outcome "done"): the truth gives the
slot's aisle cell, the work and energy, and for one pick in five a high shelf that needs a lift. Replenishment j
is `unload` (tow a pallet off a receiving dock) then `stow` (lift it into a rack row), and a pick of a later order
in that row waits for the stow: the cross-tree dependencies.

How the counts are produced (every seed, as functions of N): orders O = 11 N; picks per order from the fixed
multiset 1, 2, 3, 4 in shares 0.2, 0.3, 0.3, 0.2 (the rest 2s), shuffled, so picks P = 1 + ... summed exactly;
executable nodes = 2 O + P + 2 N (at N = 200: 10,300); unknown = P (every pick); cross-tree = N; resources =
T + 2 T + receiving docks; faults = round(N / 4 * (1 + stress)) from `sim2d.faults.schedule` (breakdowns,
energy anomalies, task failures, path blocks that close an aisle, hazard cordons). Charging docks are declared
stations (the runtime has no recharge action yet; capacities cover a mission).
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import numpy.typing as npt

from sim2d import faults as fault_gen
from sim2d.generators.build import FleetKind, candidates, make_robot, r2
from sim2d.scenario import (
    Grounding, Obstacle, Rect, Robot, Scenario, Station, Task, Truth, Zone, frozen_grid, rect_mask,
)
from sim2d.terrain import disc_mask, make_prior, make_terrain, survey_suspects

CELL = 1.0
TICK_S = 0.5
HORIZON = 6000
ARRIVAL_SHARE = 0.5  # orders arrive over the first half of the horizon
MIN_ROBOTS, MAX_ROBOTS, DEFAULT_ROBOTS = 10, 500, 100
RACK_L = 10.0  # rack row length, m
PITCH = 3.0  # a 2 m pick aisle below each 1 m rack row
CROSS = 4.0  # cross aisle between columns
WEST = 6.0  # receiving strip
WAVES = 8
PATTERN = ("amr", "amr", "amr", "lifter", "tugger")
PICKS = ((1, 0.2), (2, 0.3), (3, 0.3), (4, 0.2))

FLEET: dict[str, FleetKind] = {
    "amr": (("carry",), (6, 9), (90e3, 120e3), 0.10, (0.9, 1.1), (0.8, 1.0), (3.0, 4.0)),
    "lifter": (("carry", "lift"), (8, 12), (110e3, 140e3), 0.12, (1.1, 1.3), (1.0, 1.2), (3.0, 4.0)),
    "tugger": (("carry", "tow"), (10, 14), (130e3, 160e3), 0.12, (1.2, 1.4), (1.0, 1.2), (3.0, 4.0)),
}


class Floor:
    """The floor plan of N robots: column count, rack rows per column, and the metric bands."""

    def __init__(self, n: int) -> None:
        self.n = n
        rows_total = max(6, round(0.6 * n))
        self.cols = max(1, min(n // 10, math.ceil(math.sqrt(rows_total / 2.5))))  # teams of 10 or more
        self.rows = math.ceil(rows_total / self.cols)
        team = math.ceil(n / self.cols)
        self.park_rows = math.ceil(team / 7)
        self.width = WEST + self.cols * (RACK_L + CROSS) + 2.0
        self.y_park = 2.0
        self.y_drop = self.y_park + 2.0 * self.park_rows + 1.0
        self.y_rack = self.y_drop + 4.0
        self.y_induct = self.y_rack + PITCH * self.rows + 1.0
        self.height = self.y_induct + 4.0

    def col_x(self, c: int) -> float:
        """x of column c's west end (its cross aisle lies east of it)."""
        return WEST + c * (RACK_L + CROSS)

    def aisle(self, c: int, j: int) -> Rect:
        """The pick aisle below rack row j of column c."""
        x, y = self.col_x(c), self.y_rack + PITCH * j
        return Rect(x0=x, y0=y, x1=x + RACK_L, y1=y + 2.0)


def generate_warehouse(seed: int, stress: float = 0.0, robots: int = DEFAULT_ROBOTS) -> Scenario:
    """The warehouse for a seed, stress level and robot count (see the module docstring for the counts)."""
    rng = np.random.default_rng([seed, 7301, robots])
    fl = Floor(robots)
    shape = (int(fl.height / CELL), int(fl.width / CELL))
    zones, obstacles, stations = _layout(rng, fl)
    blocked = rect_mask([o.rect for o in obstacles], shape, CELL)
    hidden = _pallets(rng, fl, blocked)
    true_block = blocked | rect_mask([o.rect for o in hidden], shape, CELL)
    fleet, teams = _fleet(rng, fl)
    tasks, groundings = _forest(rng, fl, {z.id: z for z in zones}, teams, true_block)
    exec_ids = tuple(t.id for t in tasks if t.kind == "executable")
    sites = tuple(t.site for t in tasks if t.kind == "executable" and t.site is not None)
    truth_terrain = make_terrain(rng, shape, base_e=15.0, span_e=10.0, base_t=0.8, span_t=0.4, strips=1,
                                 strip_factor=2.5, coarse=max(4, shape[1] // 12))
    patches = [(rng.uniform(0, shape[1]), rng.uniform(0, shape[0])) for _ in range(fl.cols)]
    # a survey flags where hidden obstacles may lie, false alarms included: not surveyed, raised σ (sim2d.terrain)
    suspect = survey_suspects(seed, shape, [rect_mask([o.rect], shape, CELL) for o in hidden])
    surveyed = ~disc_mask(shape, patches, 3.0) & ~suspect
    schedule = fault_gen.schedule(
        rng, n=round(robots / 4 * (1.0 + stress)), mix=(0.3, 0.15, 0.2, 0.2, 0.15), horizon=HORIZON,
        robot_ids=tuple(r.id for r in fleet), task_ids=exec_ids, starts=tuple(r.start for r in fleet),
        sites=sites, size_m=(fl.width, fl.height), block_m=2.0, hazard_m=4.0,
    )
    trees = ("replenish", *(f"wave_{w + 1}" for w in range(WAVES)))
    resources = tuple(sorted(z.resource for z in zones if z.resource))
    return Scenario(
        name="warehouse", seed=seed, stress=float(stress), tick_s=TICK_S, width_m=fl.width, height_m=fl.height,
        cell_m=CELL, robots=fleet, tasks=tuple(tasks), trees=trees, resources=resources, zones=tuple(zones),
        stations=tuple(stations), obstacles=tuple(obstacles), prior=make_prior(truth_terrain, surveyed, suspect),
        surveyed=frozen_grid(surveyed.astype(np.float64)), faults=schedule,
        truth=Truth(terrain=truth_terrain, hidden_obstacles=tuple(hidden), groundings=tuple(groundings)),
    )


def _r(x0: float, y0: float, x1: float, y1: float) -> Rect:
    return Rect(x0=r2(x0), y0=r2(y0), x1=r2(x1), y1=r2(y1))


def _layout(rng: np.random.Generator, fl: Floor) -> tuple[list[Zone], list[Obstacle], list[Station]]:
    """Rack rows and their aisles, induct / drop / charging / receiving stations, pillars in the cross aisles."""
    zones: list[Zone] = []
    obstacles: list[Obstacle] = []
    stations: list[Station] = []
    for c in range(fl.cols):
        x = fl.col_x(c)
        for j in range(fl.rows):
            a = fl.aisle(c, j)
            zones.append(Zone(id=f"aisle_{c + 1}_{j + 1}", kind="storage", rect=a))
            obstacles.append(Obstacle(id=f"rack_{c + 1}_{j + 1}", kind="rack", rect=_r(a.x0, a.y1, a.x1, a.y1 + 1.0)))
        zones.append(Zone(id=f"induct_{c + 1}", kind="workstation", resource=f"induct_{c + 1}",
                          rect=_r(x + 3.0, fl.y_induct, x + 7.0, fl.y_induct + 3.0)))
        for d in range(2):
            zones.append(Zone(id=f"drop_{c + 1}_{d + 1}", kind="dock", resource=f"drop_{c + 1}_{d + 1}",
                              rect=_r(x + 1.0 + 5.0 * d, fl.y_drop, x + 4.0 + 5.0 * d, fl.y_drop + 3.0)))
            zones.append(Zone(id=f"charge_{c + 1}_{d + 1}", kind="charging",
                              rect=_r(x + 1.0 + 5.0 * d, 0.0, x + 4.0 + 5.0 * d, 2.0)))
        for k in range(2):
            y = r2(rng.uniform(fl.y_rack + 2.0, fl.y_induct - 2.0))
            px = x + RACK_L + 1.5 + k  # one of the cross aisle's four cells, the other three stay free
            obstacles.append(Obstacle(id=f"pillar_{c + 1}_{k + 1}", kind="pillar", rect=_r(px, y, px + 1.0, y + 1.0)))
    n_recv = max(1, fl.cols // 2)
    span = (fl.y_induct - fl.y_rack) / n_recv
    for k in range(n_recv):
        y0 = fl.y_rack + span * k + span / 2.0 - 2.0
        zones.append(Zone(id=f"recv_{k + 1}", kind="dock", resource=f"recv_{k + 1}", rect=_r(1.0, y0, 5.0, y0 + 4.0)))
    for z in zones:
        if z.kind in ("workstation", "dock", "charging"):
            cx, cy = z.rect.center()
            stations.append(Station(id=z.id, kind=z.kind, pos=(r2(math.floor(cx) + 0.5), r2(math.floor(cy) + 0.5))))
    return zones, obstacles, stations


def _pallets(rng: np.random.Generator, fl: Floor, blocked: npt.NDArray[np.bool_]) -> list[Obstacle]:
    """Hidden pallets left in pick aisles: one cell of an aisle's two, about one per 20 robots."""
    out: list[Obstacle] = []
    for k in range(max(2, fl.n // 20)):
        c, j = int(rng.integers(fl.cols)), int(rng.integers(fl.rows))
        a = fl.aisle(c, j)
        x = float(math.floor(rng.uniform(a.x0 + 1.0, a.x1 - 1.0)))
        y = a.y0 + float(rng.integers(2))
        out.append(Obstacle(id=f"pallet_{k + 1}", kind="pallet", rect=_r(x, y, x + 1.0, y + 1.0)))
    return out


def _fleet(rng: np.random.Generator, fl: Floor) -> tuple[tuple[Robot, ...], list[tuple[Robot, ...]]]:
    """N robots, robot k in team k mod T, kinds cycling `PATTERN` within a team, parked below the team's column."""
    fleet: list[Robot] = []
    for k in range(fl.n):
        team, m = k % fl.cols, k // fl.cols
        kind = PATTERN[m % len(PATTERN)]
        start = (r2(fl.col_x(team) + 1.0 + 2.0 * (m % 7)), r2(fl.y_park + 1.0 + 2.0 * (m // 7)))
        fleet.append(make_robot(rng, f"r{k + 1:03d}", kind, FLEET[kind], start))
    teams = [tuple(fleet[k] for k in range(t, fl.n, fl.cols)) for t in range(fl.cols)]
    return tuple(fleet), teams


def _slot(rng: np.random.Generator, a: Rect, free: npt.NDArray[np.bool_]) -> tuple[float, float]:
    """A truly free aisle cell of rack face `a` (its centre)."""
    for _ in range(50):
        cx = int(rng.integers(int(a.x0), int(a.x1)))
        cy = int(a.y0) + int(rng.integers(2))
        if free[cy, cx]:
            return (cx + 0.5, cy + 0.5)
    return (math.floor(a.center()[0]) + 0.5, a.y0 + 0.5)


class _Forest:
    """The forest as it is built: tasks in declaration order, the picks' groundings, candidates memoised per
    (team, capabilities) — thousands of tasks share a few answers."""

    def __init__(self, rng: np.random.Generator, fl: Floor, zone_by: dict[str, Zone],
                 teams: list[tuple[Robot, ...]], free: npt.NDArray[np.bool_]) -> None:
        self.rng, self.fl, self.zone_by, self.teams, self.free = rng, fl, zone_by, teams, free
        self.cache: dict[tuple[int, tuple[str, ...]], tuple[str, ...]] = {}
        self.tasks: list[Task] = [Task(id="replenish", tree="replenish", parent=None, kind="composite",
                                       label="replenishment")]
        self.tasks += [Task(id=f"wave_{w + 1}", tree=f"wave_{w + 1}", parent=None, kind="composite",
                            label=f"wave {w + 1}") for w in range(WAVES)]
        self.groundings: list[Grounding] = []

    def cand(self, team: int, caps: tuple[str, ...]) -> tuple[str, ...]:
        """The robots of `team` that can do `caps`."""
        key = (team, caps)
        if key not in self.cache:
            self.cache[key] = candidates(caps, self.teams[team])
        return self.cache[key]

    def site(self, zone: str) -> tuple[float, float]:
        return _centre(self.zone_by[zone].rect)

    def order(self, i: int, size: int, arrival: int, tree: str, feeds: dict[tuple[int, int], tuple[int, int]]) -> None:
        """Order i of column i mod T: its composite, tote, `size` ungrounded picks (their truth grounded by the
        tote finishing) and drop."""
        rng, c = self.rng, i % self.fl.cols
        oid, induct = f"o{i + 1:05d}", f"induct_{c + 1}"
        self.tasks.append(Task(id=oid, tree=tree, parent=tree, kind="composite", label=f"order {i + 1}"))
        tote = Task(id=f"{oid}.tote", tree=tree, parent=oid, kind="executable", label=f"tote order {i + 1}",
                    capabilities=("carry",), work=r2(rng.uniform(8, 16)), energy=r2(rng.uniform(200, 400)),
                    resources=(induct,), zone=induct, site=self.site(induct), earliest=arrival,
                    candidates=self.cand(c, ("carry",)))
        self.tasks.append(tote)
        picks: list[str] = []
        for p in range(size):
            feed = feeds.get((i, p))
            j = feed[1] if feed else int(rng.integers(self.fl.rows))
            a = self.fl.aisle(c, j)
            caps: tuple[str, ...] = ("carry", "lift") if rng.random() < 0.2 else ("carry",)
            prior = Task(id=f"{oid}.p{p + 1}", tree=tree, parent=oid, kind="executable", label=f"pick order {i + 1}",
                         preds=(tote.id, f"rep.{feed[0] + 1:04d}.stow") if feed else (tote.id,),
                         capabilities=("carry",), work=30.0, energy=600.0, zone=f"aisle_{c + 1}_{j + 1}",
                         site=_centre(a), candidates=self.cand(c, ("carry",)), grounded_at_start=False)
            true = msgspec.structs.replace(prior, capabilities=caps, work=r2(rng.uniform(15, 60)),
                                           energy=r2(rng.uniform(350, 950)), site=_slot(rng, a, self.free),
                                           candidates=self.cand(c, caps))
            self.groundings.append(Grounding(node=prior.id, trigger="outcome", trigger_node=tote.id,
                                             outcome="done", attrs=true))
            picks.append(prior.id)
            self.tasks.append(prior)
        dz = f"drop_{c + 1}_{int(rng.integers(2)) + 1}"
        dcaps = ("tow",) if size >= 3 else ("carry",)
        self.tasks.append(Task(id=f"{oid}.drop", tree=tree, parent=oid, kind="executable", label=f"drop order {i + 1}",
                               preds=tuple(picks), capabilities=dcaps, work=r2(rng.uniform(10, 20)),
                               energy=r2(rng.uniform(250, 500)), resources=(dz,), zone=dz, site=self.site(dz),
                               candidates=self.cand(c, dcaps)))

    def replenishment(self, j: int, c: int, row: int, arrival: int) -> None:
        """Replenishment j into rack row `row` of column c: unload at a receiving dock, then stow."""
        rng = self.rng
        rid, recv, aisle = f"rep.{j + 1:04d}", f"recv_{j % max(1, self.fl.cols // 2) + 1}", f"aisle_{c + 1}_{row + 1}"
        self.tasks.append(Task(id=rid, tree="replenish", parent="replenish", kind="composite",
                               label=f"replenish {j + 1}"))
        self.tasks.append(Task(id=f"{rid}.unload", tree="replenish", parent=rid, kind="executable",
                               label=f"unload pallet {j + 1}", capabilities=("tow",), work=r2(rng.uniform(20, 40)),
                               energy=r2(rng.uniform(600, 1200)), resources=(recv,), zone=recv, site=self.site(recv),
                               earliest=arrival // 2, candidates=self.cand(c, ("tow",))))
        self.tasks.append(Task(id=f"{rid}.stow", tree="replenish", parent=rid, kind="executable",
                               label=f"stow pallet {j + 1}", preds=(f"{rid}.unload",), capabilities=("lift",),
                               work=r2(rng.uniform(25, 50)), energy=r2(rng.uniform(700, 1300)), zone=aisle,
                               site=self.site(aisle), candidates=self.cand(c, ("lift",))))


def _forest(rng: np.random.Generator, fl: Floor, zone_by: dict[str, Zone], teams: list[tuple[Robot, ...]],
            true_block: npt.NDArray[np.bool_]) -> tuple[list[Task], list[Grounding]]:
    """Every task (roots, orders in arrival order, then the replenishments) and the picks' groundings."""
    n_orders = 11 * fl.n
    sizes = np.full(n_orders, 2, dtype=np.int64)
    at = 0
    for size, share in PICKS:
        k = round(share * n_orders)
        sizes[at:at + k] = size
        at += k
    sizes = rng.permutation(sizes)
    window = int(ARRIVAL_SHARE * HORIZON)
    arrivals = np.sort(rng.integers(0, window, size=n_orders)).tolist()
    # replenishment j feeds pick p of a later order i, in rack row `row`: (i, p) -> (j, row)
    late = [i for i in range(n_orders) if arrivals[i] >= window // 5]
    feeds: dict[tuple[int, int], tuple[int, int]] = {}
    for j, li in enumerate(sorted(rng.choice(len(late), size=min(fl.n, len(late)), replace=False).tolist())):
        i = late[li]
        feeds[(i, int(rng.integers(int(sizes[i]))))] = (j, int(rng.integers(fl.rows)))
    f = _Forest(rng, fl, zone_by, teams, ~true_block)
    for i in range(n_orders):
        arrival = int(arrivals[i])
        f.order(i, int(sizes[i]), arrival, f"wave_{min(WAVES, arrival * WAVES // window + 1)}", feeds)
    for (i, _p), (j, row) in sorted(feeds.items(), key=lambda kv: kv[1][0]):
        f.replenishment(j, i % fl.cols, row, int(arrivals[i]))
    return f.tasks, f.groundings


def _centre(r: Rect) -> tuple[float, float]:
    """The centre of the cell at the rect's centre."""
    cx, cy = r.center()
    return (r2(math.floor(cx / CELL) * CELL + CELL / 2), r2(math.floor(cy / CELL) * CELL + CELL / 2))
