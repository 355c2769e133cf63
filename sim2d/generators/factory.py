"""The indoor factory scenario (paper Sec. 4, primary industrial validation; Table 2 row "Factory").

Layout (60 m x 40 m, 1 m cells): storage racks on the west, three aisle-like lanes (north, south, centre) that
are non-shareable resources, two kitting stations, assembly cells, an inspection booth and a rework cell, shipping
docks on the east, a charger in the south. Twelve heterogeneous robots (tuggers, pickers, assemblers, inspectors,
a forklift) start in a row near the charger.

Forest: five macro trees — replenishment, kitting, assembly, inspection, shipping — each with one composite per
product line (four: pump, valve, fan, drive) and executable leaves per product:
replenishment 3 (pick, move, stock), kitting 3 (collect, kit, stage), assembly 4 (fetch, mount, fasten, test),
inspection 3 (visual, measure, release), shipping 4 (pack, label, load, dispatch) = 17 x 4 = 68 visible leaves.
Cross-tree dependencies are exactly 16: stock->collect, stage->fetch, test->visual, release->pack per product.

How the Table-2 numbers are produced (every seed):
- executable nodes = 68 visible + 4 hidden = 72. Exactly two of the four `measure` inspections fail in truth
  (which two is seeded); each failure reveals two hidden rework nodes (rework fix at the rework cell, re-inspect at
  the booth) and the edge reinspect -> release.
- unknown = the 4 hidden rework nodes + k visible leaves with `grounded_at_start=False`, where the target share is
  drawn uniformly in [0.30, 0.40] and k = round(share * 72) - 4, so 22..29 of 72 (30.6%..40.3%, inside 28-42%).
  Half of those ground by sensing their true site, half by their in-tree predecessor finishing (outcome "done").
  Their prior attributes are nominal; the truth changes work, energy, site and sometimes adds a capability.
- `stress` in [0, 1] raises the disturbance rate (faults = round(3 + 17 * stress), more misplaced pallets) and
  the resource contention (three assembly cells below 0.5, two from 0.5; two docks below 0.75, one from 0.75).
"""

from __future__ import annotations

import msgspec
import numpy as np
import numpy.typing as npt

from sim2d import faults as fault_gen
from sim2d.generators.build import FleetKind, candidates, free_point, make_robot, r2
from sim2d.scenario import (
    Grounding, Obstacle, Rect, Robot, Scenario, Station, Task, Truth, Zone, frozen_grid, rect_mask,
)
from sim2d.terrain import disc_mask, make_prior, make_terrain, survey_suspects

W_M, H_M, CELL = 60.0, 40.0, 1.0
TICK_S = 0.5
HORIZON = 9000
PRODUCTS = ("pump", "valve", "fan", "drive")
TREES = ("replenishment", "kitting", "assembly", "inspection", "shipping")

FLEET: dict[str, FleetKind] = {
    "tugger": (("transport", "lift"), (6, 9), (150e3, 200e3), 0.12, (0.9, 1.1), (0.8, 1.0), (4.0, 6.0)),
    "picker": (("pick", "pack", "transport"), (8, 12), (120e3, 160e3), 0.12, (1.0, 1.2), (0.9, 1.1), (4.0, 6.0)),
    "assembler": (("assemble", "fasten", "pick"), (10, 14), (120e3, 150e3), 0.15, (1.1, 1.3), (1.0, 1.2), (3.0, 5.0)),
    "inspector": (("inspect", "pick"), (8, 10), (100e3, 130e3), 0.10, (0.8, 1.0), (0.8, 1.0), (7.0, 9.0)),
    "forklift": (("lift", "transport", "pack"), (12, 16), (220e3, 260e3), 0.15, (1.2, 1.4), (1.1, 1.3), (4.0, 5.0)),
}
ROSTER = ("tugger",) * 4 + ("picker",) * 3 + ("assembler",) * 2 + ("inspector",) * 2 + ("forklift",)

# leaf name -> (tree, capabilities, nominal work, nominal energy J)
LEAVES: dict[str, tuple[str, tuple[str, ...], float, float]] = {
    "pick": ("replenishment", ("pick",), 60, 2500),
    "move": ("replenishment", ("transport",), 40, 1800),
    "stock": ("replenishment", ("lift",), 50, 2200),
    "collect": ("kitting", ("pick",), 50, 1500),
    "kit": ("kitting", ("pick",), 90, 2000),
    "stage": ("kitting", ("transport",), 40, 1500),
    "fetch": ("assembly", ("transport",), 40, 1500),
    "mount": ("assembly", ("assemble",), 140, 4000),
    "fasten": ("assembly", ("fasten",), 110, 3500),
    "test": ("assembly", ("inspect",), 60, 1500),
    "visual": ("inspection", ("inspect",), 50, 900),
    "measure": ("inspection", ("inspect",), 80, 1200),
    "release": ("inspection", ("inspect",), 20, 400),
    "pack": ("shipping", ("pack",), 70, 2000),
    "label": ("shipping", ("pack",), 30, 600),
    "load": ("shipping", ("lift",), 60, 2800),
    "dispatch": ("shipping", ("transport",), 50, 2000),
}
ORDER = {tree: [name for name, spec in LEAVES.items() if spec[0] == tree] for tree in TREES}
PREFIX = {"replenishment": "rep", "kitting": "kit", "assembly": "asm", "inspection": "insp", "shipping": "ship"}
CROSS = (("stock", "collect"), ("stage", "fetch"), ("test", "visual"), ("release", "pack"))


def _r(x0: float, y0: float, x1: float, y1: float) -> Rect:
    return Rect(x0=float(x0), y0=float(y0), x1=float(x1), y1=float(y1))


def _layout(stress: float) -> tuple[list[Zone], list[Obstacle], list[Station]]:
    n_asm = 3 if stress < 0.5 else 2
    n_dock = 2 if stress < 0.75 else 1
    zones = [
        Zone(id="storage", kind="storage", rect=_r(2, 4, 12, 36)),
        Zone(id="lane_n", kind="lane", rect=_r(13, 31, 52, 34), resource="lane_n"),
        Zone(id="lane_s", kind="lane", rect=_r(13, 5, 52, 8), resource="lane_s"),
        Zone(id="lane_c", kind="lane", rect=_r(28, 8, 31, 31), resource="lane_c"),
        Zone(id="kit_1", kind="kitting", rect=_r(15, 22, 20, 27), resource="kit_1"),
        Zone(id="kit_2", kind="kitting", rect=_r(15, 12, 20, 17), resource="kit_2"),
    ]
    for j, (y0, y1) in enumerate(((24, 29), (16, 21), (9, 14))[:n_asm]):
        zones.append(Zone(id=f"asm_{j + 1}", kind="assembly", rect=_r(33, y0, 39, y1), resource=f"asm_{j + 1}"))
    zones += [
        Zone(id="insp", kind="inspection", rect=_r(43, 22, 48, 27), resource="insp"),
        Zone(id="rework", kind="rework", rect=_r(43, 12, 48, 17), resource="rework"),
    ]
    for j, (y0, y1) in enumerate(((24, 30), (10, 16))[:n_dock]):
        zones.append(Zone(id=f"dock_{j + 1}", kind="dock", rect=_r(53, y0, 58, y1), resource=f"dock_{j + 1}"))
    zones.append(Zone(id="charge", kind="charging", rect=_r(22, 1, 27, 4)))
    obstacles = [
        Obstacle(id="wall_s", kind="wall", rect=_r(0, 0, 60, 1)),
        Obstacle(id="wall_n", kind="wall", rect=_r(0, 39, 60, 40)),
        Obstacle(id="wall_w", kind="wall", rect=_r(0, 0, 1, 40)),
        Obstacle(id="wall_e", kind="wall", rect=_r(59, 0, 60, 40)),
        Obstacle(id="conveyor_1", kind="machine", rect=_r(22, 12, 26, 16)),
        Obstacle(id="conveyor_2", kind="machine", rect=_r(22, 22, 26, 26)),
        Obstacle(id="partition_n", kind="wall", rect=_r(41, 20, 42, 29)),
        Obstacle(id="partition_s", kind="wall", rect=_r(41, 9, 42, 18)),
        Obstacle(id="office", kind="wall", rect=_r(49, 35, 59, 39)),
    ]
    for j, x in enumerate((4.0, 7.5, 11.0)):
        obstacles.append(Obstacle(id=f"rack_{j + 1}a", kind="rack", rect=_r(x, 6, x + 1, 19)))
        obstacles.append(Obstacle(id=f"rack_{j + 1}b", kind="rack", rect=_r(x, 21, x + 1, 34)))
    stations = [Station(id="charger", kind="charging", pos=(24.5, 2.5))]
    stations += [Station(id=z.id, kind=z.kind, pos=z.rect.center()) for z in zones if z.kind not in ("lane",)]
    return zones, obstacles, stations


def _resources_for(name: str, i: int, n_asm: int, n_dock: int) -> tuple[str | None, tuple[str, ...]]:
    kit = f"kit_{i % 2 + 1}"
    asm = f"asm_{i % n_asm + 1}"
    dock = f"dock_{i % n_dock + 1}"
    lane = "lane_n" if i % 2 == 0 else "lane_s"
    table: dict[str, tuple[str | None, tuple[str, ...]]] = {
        "pick": ("storage", ()),
        "move": (lane, (lane,)),
        "stock": (kit, (kit,)),
        "collect": (kit, (kit,)),
        "kit": (kit, (kit,)),
        "stage": ("lane_c", ("lane_c",)),
        "fetch": (asm, (lane,)),
        "mount": (asm, (asm,)),
        "fasten": (asm, (asm,)),
        "test": (asm, (asm,)),
        "visual": ("insp", ("insp",)),
        "measure": ("insp", ("insp",)),
        "release": ("insp", ()),
        "pack": (dock, (dock,)),
        "label": (dock, (dock,)),
        "load": (dock, (dock,)),
        "dispatch": (dock, (dock, lane)),
    }
    return table[name]


def generate_factory(seed: int, stress: float = 0.0) -> Scenario:
    """The factory scenario for a seed and stress level (see module docstring for the counts)."""
    rng = np.random.default_rng([seed, 7001])
    zones, obstacles, stations = _layout(stress)
    zone_by = {z.id: z for z in zones}
    shape = (int(H_M / CELL), int(W_M / CELL))
    blocked = rect_mask([o.rect for o in obstacles], shape, CELL)
    fleet = tuple(make_robot(rng, f"r{k + 1:02d}", kind, FLEET[kind], (14.5 + 2.0 * k, 2.5))
                  for k, kind in enumerate(ROSTER))
    tasks, leaf_ids = _tasks(rng, zones, fleet, stress)
    groundings = _rework(rng, zone_by, fleet)
    tasks = _unknown(rng, tasks, leaf_ids, zone_by, blocked, fleet, groundings)
    hidden = _pallets(rng, zone_by, blocked, stress)
    truth_terrain = make_terrain(
        rng, shape, base_e=15.0, span_e=10.0, base_t=0.8, span_t=0.4, strips=1, strip_factor=2.5, coarse=5
    )
    patches = [(rng.uniform(5, 55), rng.uniform(5, 35)) for _ in range(4)]
    # a survey flags where hidden obstacles may lie, false alarms included: not surveyed, raised σ (sim2d.terrain)
    suspect = survey_suspects(seed, shape, [rect_mask([o.rect], shape, CELL) for o in hidden])
    surveyed = ~disc_mask(shape, patches, 4.0) & ~suspect
    sites = tuple(t.site for t in tasks if t.site is not None)
    schedule = fault_gen.schedule(
        rng, n=round(3 + 17 * stress), mix=(0.25, 0.15, 0.25, 0.15, 0.2), horizon=HORIZON,
        robot_ids=tuple(r.id for r in fleet), task_ids=tuple(leaf_ids), starts=tuple(r.start for r in fleet),
        sites=sites, size_m=(W_M, H_M), block_m=2.0, hazard_m=4.0,
    )
    resources = tuple(sorted({z.resource for z in zones if z.resource}))
    return Scenario(
        name="factory", seed=seed, stress=float(stress), tick_s=TICK_S, width_m=W_M, height_m=H_M, cell_m=CELL,
        robots=fleet, tasks=tuple(tasks), trees=TREES, resources=resources, zones=tuple(zones),
        stations=tuple(stations), obstacles=tuple(obstacles), prior=make_prior(truth_terrain, surveyed, suspect),
        surveyed=frozen_grid(surveyed.astype(np.float64)), faults=schedule,
        truth=Truth(terrain=truth_terrain, hidden_obstacles=tuple(hidden), groundings=tuple(groundings)),
    )


def _tasks(rng: np.random.Generator, zones: list[Zone], fleet: tuple[Robot, ...], stress: float
           ) -> tuple[list[Task], list[str]]:
    """The five trees' composites, one per product, each a chain of the tree's leaves (`ORDER`) with the `CROSS`
    edges between trees; all tasks and the leaf ids."""
    zone_by = {z.id: z for z in zones}
    n_asm = sum(1 for z in zones if z.kind == "assembly")
    n_dock = sum(1 for z in zones if z.kind == "dock")
    tasks: list[Task] = [Task(id=tree, tree=tree, parent=None, kind="composite", label=tree) for tree in TREES]
    leaf_ids: list[str] = []
    for i, prod in enumerate(PRODUCTS):
        for tree in TREES:
            comp = f"{PREFIX[tree]}.{prod}"
            tasks.append(Task(id=comp, tree=tree, parent=tree, kind="composite", label=f"{tree} {prod}"))
            prev: str | None = None
            for name in ORDER[tree]:
                zone, res = _resources_for(name, i, n_asm, n_dock)
                preds: list[str] = [prev] if prev else []
                preds += [f"{PREFIX[LEAVES[a][0]]}.{prod}.{a}" for a, b in CROSS if b == name]
                site = zone_by[zone].rect.center() if zone else None
                leaf = _leaf(rng, f"{comp}.{name}", name, i, prod, tuple(preds), zone, res, site, fleet, stress)
                tasks.append(leaf)
                leaf_ids.append(leaf.id)
                prev = leaf.id
    return tasks, leaf_ids


def _leaf(rng: np.random.Generator, tid: str, name: str, i: int, prod: str, preds: tuple[str, ...],
          zone: str | None, res: tuple[str, ...], site: tuple[float, float] | None, fleet: tuple[Robot, ...],
          stress: float) -> Task:
    """Leaf `name` of product i: work and energy drawn around nominal; picks staggered, dispatches due by a deadline."""
    tree, caps, work, energy = LEAVES[name]
    earliest = 60 * i if name == "pick" else None
    deadline = int(rng.integers(int(HORIZON * (0.75 - 0.25 * stress)), HORIZON)) if name == "dispatch" else None
    return Task(
        id=tid, tree=tree, parent=tid.rsplit(".", 1)[0], kind="executable", label=f"{name} {prod}",
        preds=preds, capabilities=caps,
        work=r2(work * rng.uniform(0.8, 1.25)), energy=r2(energy * rng.uniform(0.8, 1.25)),
        resources=res, zone=zone, site=(r2(site[0]), r2(site[1])) if site else None,
        earliest=earliest, deadline=deadline, candidates=candidates(caps, fleet),
    )


def _rework(rng: np.random.Generator, zone_by: dict[str, Zone], fleet: tuple[Robot, ...]) -> list[Grounding]:
    """Two products whose measurement fails: the rework and re-inspection its failure reveals, before release."""
    groundings: list[Grounding] = []
    for i in sorted(rng.choice(len(PRODUCTS), size=2, replace=False).tolist()):
        prod = PRODUCTS[i]
        comp = f"insp.{prod}"
        measure = f"{comp}.measure"
        fix_caps = ("assemble", "fasten")
        fix = Task(
            id=f"{comp}.rework", tree="inspection", parent=comp, kind="executable", label=f"rework {prod}",
            preds=(measure,), capabilities=fix_caps, work=r2(120 * rng.uniform(0.8, 1.3)),
            energy=r2(3500 * rng.uniform(0.8, 1.3)), resources=("rework",), zone="rework",
            site=zone_by["rework"].rect.center(), candidates=candidates(fix_caps, fleet), grounded_at_start=False,
        )
        again = Task(
            id=f"{comp}.reinspect", tree="inspection", parent=comp, kind="executable", label=f"re-inspect {prod}",
            preds=(fix.id,), capabilities=("inspect",), work=r2(70 * rng.uniform(0.8, 1.3)),
            energy=r2(1100 * rng.uniform(0.8, 1.3)), resources=("insp",), zone="insp",
            site=zone_by["insp"].rect.center(), candidates=candidates(("inspect",), fleet), grounded_at_start=False,
        )
        groundings.append(
            Grounding(
                node=f"{comp}.rework_group", trigger="outcome", trigger_node=measure, outcome="fail",
                children=(fix, again), add_preds=((f"{comp}.release", again.id),),
            )
        )
    return groundings


def _unknown(rng: np.random.Generator, tasks: list[Task], leaf_ids: list[str], zone_by: dict[str, Zone],
             blocked: npt.NDArray[np.bool_], fleet: tuple[Robot, ...], groundings: list[Grounding]) -> list[Task]:
    """The tasks with 30-40% of the leaves not grounded at start; the groundings revealing their truth (sensing the
    site, or every other one its in-tree predecessor finishing) appended to `groundings`."""
    by_id = {t.id: t for t in tasks}
    failing = {g.trigger_node for g in groundings if g.outcome == "fail"}  # a failing inspection never ends "done"
    share = rng.uniform(0.30, 0.40)
    chosen = sorted(rng.choice(len(leaf_ids), size=round(share * 72) - 4, replace=False).tolist())
    for n, idx in enumerate(chosen):
        t = by_id[leaf_ids[idx]]
        zone = zone_by[t.zone] if t.zone else None
        site = free_point(rng, zone.rect, blocked, CELL) if zone else t.site
        caps = t.capabilities
        if rng.random() < 0.2 and caps in (("transport",), ("pack",)):
            caps = tuple(sorted((*caps, "lift")))
        true = msgspec.structs.replace(
            t, work=r2(t.work * rng.uniform(0.7, 1.6)), energy=r2(t.energy * rng.uniform(0.8, 1.4)), site=site,
            capabilities=caps, candidates=candidates(caps, fleet), grounded_at_start=False,
        )
        in_tree = [p for p in t.preds if by_id[p].tree == t.tree]
        if n % 2 == 1 and in_tree and in_tree[0] not in failing:
            g = Grounding(node=t.id, trigger="outcome", trigger_node=in_tree[0], outcome="done", attrs=true)
        else:
            g = Grounding(node=t.id, trigger="sense", site=site, attrs=true)
        groundings.append(g)
        by_id[t.id] = msgspec.structs.replace(t, grounded_at_start=False)
    return [by_id[t.id] for t in tasks]


def _pallets(rng: np.random.Generator, zone_by: dict[str, Zone], blocked: npt.NDArray[np.bool_], stress: float
             ) -> list[Obstacle]:
    """Hidden pallets dropped in the lanes, more under stress."""
    hidden: list[Obstacle] = []
    free_zones = [zone_by["lane_n"], zone_by["lane_s"], zone_by["lane_c"]]
    for j in range(2 + round(4 * stress)):
        z = free_zones[j % len(free_zones)]
        p = free_point(rng, z.rect, blocked, CELL)
        hidden.append(Obstacle(id=f"pallet_{j + 1}", kind="pallet", rect=_r(p[0] - 0.5, p[1] - 0.5, p[0] + 1.5, p[1] + 0.5)))
    return hidden
