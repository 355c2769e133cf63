"""Remote-construction benchmarks (paper Sec. 4, Table 2 rows Small, Medium, Large, XL).

A square map of 2 m cells with a base camp (robot starts, charger) in the south-west, three material depots whose
loading bays are non-shareable resources, construction sites (one task tree each), known rock outcrops, hidden
obstacle regions, high-cost mud/sand bands in the true terrain, and a sparse prior: the governor's terrain belief
is right only on surveyed discs (base camp, depots, a few survey points) and is the field mean with inflated sigma
elsewhere. Cranes and mixers are non-shareable resources shared by all sites (fewer per site in Large).

Each site tree is: root `sK` -> five phase composites (survey, clear, foundation, structure, finish) -> executable
leaves. A leaf of phase q depends on one or two units of phase q-1 in its tree; cross-tree edges go from phase
1 or 2 of one site to a later phase of another (acyclic by phase index).

How the Table-2 numbers are produced (every seed): with N exec nodes, R robots, unknown share u
(Small 76/6/0.25, Medium 207/12/0.45, Large 328/20/0.60, XL 704/24/0.70):
- the N final leaves are split over the sites (N // S each, the remainder to random sites, then a few moved between
  random sites), so executable nodes = N exactly in the final (truth) forest;
- unknown = U = round(u * N) final leaves: about 40% of U are hidden leaves grouped (2-3 adjacent leaves of one
  phase) under a placeholder that the governor sees as ONE ungrounded executable node; grounding it turns it into
  a composite and reveals its hidden children (the placeholder then no longer counts as executable); the rest are
  visible leaves with `grounded_at_start=False` whose work, energy, site and sometimes capabilities differ in
  truth. 70% ground by sensing their site, 30% by a predecessor finishing. So the unknown share is U/N, within
  half a node of the target.
- faults: Small none; Medium 12, Large 28, XL 40 (times 1 + stress), drawn by `sim2d.faults.schedule`.
"""

from __future__ import annotations

import msgspec
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from sim2d import faults as fault_gen
from sim2d.generators.build import FleetKind, candidates, free_point, make_robot, r2
from sim2d.scenario import (
    Grounding, Obstacle, Rect, Robot, Scenario, Station, Task, Terrain, Truth, Zone, frozen_grid, rect_mask,
)
from sim2d.terrain import disc_mask, make_prior, make_terrain, survey_suspects

CELL = 2.0
TICK_S = 0.5
PHASES = ("survey", "clear", "foundation", "structure", "finish")
PHASE_WEIGHT = (0.0, 0.2, 0.3, 0.35, 0.15)


class Config(msgspec.Struct, frozen=True):
    """Per-scale generator parameters."""

    robots: int
    nodes: int
    unknown: float
    sites: int
    cells: int
    faults: int
    known_obstacles: int
    hidden_obstacles: int
    cranes: int
    mixers: int
    horizon: int


CONFIGS: dict[str, Config] = {
    "small": Config(6, 76, 0.25, 4, 60, 0, 5, 3, 2, 1, 6000),
    "medium": Config(12, 207, 0.45, 8, 80, 12, 8, 6, 3, 2, 9000),
    "large": Config(20, 328, 0.60, 12, 100, 28, 12, 10, 3, 2, 12000),
    "xl": Config(24, 704, 0.70, 20, 120, 40, 16, 14, 5, 3, 16000),
}

# Capacities are sized so that a mission's total travel and execution demand fits the team above its reserves:
# no recharging is modelled, so the energy predicate bounds each commitment, not the mission as a whole.
FLEET: dict[str, FleetKind] = {
    "surveyor": (("survey", "inspect"), (5, 8), (750e3, 960e3), 0.10, (0.7, 0.9), (0.7, 0.9), (14.0, 18.0)),
    "excavator": (("excavate", "haul"), (14, 20), (1500e3, 1950e3), 0.12, (1.2, 1.5), (1.2, 1.4), (8.0, 10.0)),
    "hauler": (("haul", "lift"), (10, 14), (1350e3, 1800e3), 0.12, (1.0, 1.3), (0.9, 1.1), (8.0, 10.0)),
    "builder": (("build", "weld", "lift"), (12, 16), (1200e3, 1560e3), 0.12, (1.0, 1.2), (1.0, 1.2), (8.0, 10.0)),
    "lifter": (("lift", "build", "inspect"), (10, 14), (1260e3, 1680e3), 0.12, (1.1, 1.3), (1.0, 1.2), (9.0, 11.0)),
}
PATTERN = ("surveyor", "excavator", "hauler", "builder", "lifter", "hauler")

# phase -> leaf kinds: (name, capabilities, nominal work, nominal energy J, where: site|quarry|steel|lumber, resource)
LeafKind = tuple[str, tuple[str, ...], float, float, str, str | None]
KINDS: dict[str, tuple[LeafKind, ...]] = {
    "survey": (("survey", ("survey",), 60, 4000, "site", None),),
    "clear": (("clear_debris", ("excavate",), 160, 14000, "site", None), ("haul_spoil", ("haul",), 90, 9000, "site", None)),
    "foundation": (
        ("excavate_footing", ("excavate",), 200, 18000, "site", None),
        ("haul_gravel", ("haul",), 80, 8000, "quarry", "bay_quarry"),
        ("pour", ("build",), 180, 12000, "site", "mixer"),
    ),
    "structure": (
        ("lift_frame", ("build", "lift"), 220, 16000, "site", "crane"),
        ("weld", ("weld",), 160, 10000, "site", None),
        ("haul_steel", ("haul",), 80, 8000, "steel", "bay_steel"),
        ("haul_lumber", ("haul",), 70, 7000, "lumber", "bay_lumber"),
    ),
    "finish": (("inspect", ("inspect",), 60, 3000, "site", None), ("grade", ("excavate",), 120, 10000, "site", None)),
}


def _overlap(a: Rect, b: Rect, margin: float) -> bool:
    return not (a.x1 + margin <= b.x0 or b.x1 + margin <= a.x0 or a.y1 + margin <= b.y0 or b.y1 + margin <= a.y0)


def _place(rng: np.random.Generator, side: float, size: tuple[float, float], avoid: list[Rect], margin: float,
           lo: float = 0.04) -> Rect | None:
    for _ in range(300):
        w, h = rng.uniform(*size), rng.uniform(*size)
        x0 = rng.uniform(lo * side, 0.97 * side - w)
        y0 = rng.uniform(lo * side, 0.97 * side - h)
        r = Rect(x0=r2(x0), y0=r2(y0), x1=r2(x0 + w), y1=r2(y0 + h))
        if not any(_overlap(r, a, margin) for a in avoid):
            return r
    return None


def generate_construction(name: str, seed: int, stress: float = 0.0) -> Scenario:
    """A remote-construction scenario of one scale (see module docstring for the counts)."""
    cfg = CONFIGS[name]
    rng = np.random.default_rng([seed, 7002, cfg.nodes])
    side = cfg.cells * CELL
    base, zones, depots, site_rects = _layout(rng, cfg, side)
    obstacles, hidden, blocked = _obstacles(rng, cfg, side, base, [z.rect for z in zones])
    fleet = _fleet(rng, cfg, base)
    trees = tuple(f"s{k + 1}" for k in range(cfg.sites))
    unknown_target = round(cfg.unknown * cfg.nodes)
    tasks, units, members, hidden_count = _site_trees(rng, cfg, trees, site_rects, depots, blocked, fleet,
                                                      round(0.4 * unknown_target))
    preds = _preds(rng, cfg, units, members)
    groundings = _ground(rng, members, preds, zones, blocked, fleet, unknown_target - hidden_count, tasks)
    _delay(rng, tasks, cfg.horizon)
    truth_terrain, surveyed, suspect = _terrain(rng, seed, cfg, base, depots, hidden)
    exec_ids = tuple(sorted(c.id for m in members.values() for c in m if len(m) == 1))
    schedule = fault_gen.schedule(
        rng, n=round(cfg.faults * (1.0 + stress)), mix=(0.25, 0.2, 0.2, 0.15, 0.2), horizon=cfg.horizon,
        robot_ids=tuple(r.id for r in fleet), task_ids=exec_ids, starts=tuple(r.start for r in fleet),
        sites=tuple(r.center() for r in site_rects), size_m=(side, side), block_m=6.0, hazard_m=12.0,
    )
    resources = tuple(sorted(
        [f"crane_{i + 1}" for i in range(cfg.cranes)] + [f"mixer_{i + 1}" for i in range(cfg.mixers)]
        + [f"bay_{d}" for d in depots]
    ))
    stations = [Station(id="charger", kind="charging", pos=(r2(base.x0 + 2.0), r2(base.y1 - 2.0)))]
    stations += [Station(id=d, kind="depot", pos=(r2(r.center()[0]), r2(r.center()[1]))) for d, r in depots.items()]
    return Scenario(
        name=name, seed=seed, stress=float(stress), tick_s=TICK_S, width_m=side, height_m=side, cell_m=CELL,
        robots=fleet, tasks=tuple(tasks), trees=trees, resources=resources, zones=tuple(zones),
        stations=tuple(stations), obstacles=tuple(obstacles), prior=make_prior(truth_terrain, surveyed, suspect),
        surveyed=frozen_grid(surveyed.astype(np.float64)), faults=schedule,
        truth=Truth(terrain=truth_terrain, hidden_obstacles=tuple(hidden), groundings=tuple(groundings)),
    )


def _layout(rng: np.random.Generator, cfg: Config, side: float) -> tuple[Rect, list[Zone], dict[str, Rect], list[Rect]]:
    """The base camp in the south-west, then the three depots and the sites placed apart from it and each other."""
    base = Rect(x0=2 * CELL, y0=2 * CELL, x1=r2(0.2 * side), y1=r2(0.2 * side))
    zones: list[Zone] = [Zone(id="base", kind="base", rect=base)]
    avoid: list[Rect] = [base]
    depots: dict[str, Rect] = {}
    for d in ("quarry", "steel", "lumber"):
        r = _place(rng, side, (10.0, 14.0), avoid, 8.0, lo=0.25)
        assert r is not None
        depots[d] = r
        avoid.append(r)
        zones.append(Zone(id=d, kind="depot", rect=r, resource=f"bay_{d}"))
    site_rects: list[Rect] = []
    for k in range(cfg.sites):
        r = _place(rng, side, (10.0, 12.0), avoid, 6.0, lo=0.22)
        assert r is not None
        site_rects.append(r)
        avoid.append(r)
        zones.append(Zone(id=f"site_{k + 1}", kind="site", rect=r))
    return base, zones, depots, site_rects


def _obstacles(rng: np.random.Generator, cfg: Config, side: float, base: Rect, avoid: list[Rect]
               ) -> tuple[list[Obstacle], list[Obstacle], npt.NDArray[np.bool_]]:
    """Known rocks and hidden obstacles off the zones; the true blocking, with every cell cut off from base."""
    obstacles: list[Obstacle] = []
    for j in range(cfg.known_obstacles):
        r = _place(rng, side, (4.0, 14.0), avoid + [o.rect for o in obstacles], 4.0)
        if r is not None:
            obstacles.append(Obstacle(id=f"rock_{j + 1}", kind="rock", rect=r))
    hidden: list[Obstacle] = []
    for j in range(cfg.hidden_obstacles):
        r = _place(rng, side, (4.0, 12.0), avoid + [o.rect for o in obstacles + hidden], 4.0)
        if r is not None:
            hidden.append(Obstacle(id=f"hidden_{j + 1}", kind="unknown_obstacle", rect=r))
    blocked = rect_mask([o.rect for o in obstacles + hidden], (cfg.cells, cfg.cells), CELL)
    labels, _ = ndimage.label(~blocked)
    home = labels[int(base.center()[1] // CELL), int(base.center()[0] // CELL)]
    return obstacles, hidden, blocked | (labels != home)


def _fleet(rng: np.random.Generator, cfg: Config, base: Rect) -> tuple[Robot, ...]:
    """The robots, kinds in `PATTERN` order, parked in rows of six at base."""
    fleet: list[Robot] = []
    for k in range(cfg.robots):
        kind = PATTERN[k % len(PATTERN)]
        start = (r2(base.x0 + 3.0 + 4.0 * (k % 6)), r2(base.y0 + 3.0 + 4.0 * (k // 6)))
        fleet.append(make_robot(rng, f"r{k + 1:02d}", kind, FLEET[kind], start))
    return tuple(fleet)


def _site_trees(rng: np.random.Generator, cfg: Config, trees: tuple[str, ...], site_rects: list[Rect],
                depots: dict[str, Rect], blocked: npt.NDArray[np.bool_], fleet: tuple[Robot, ...], hidden_target: int
                ) -> tuple[list[Task], list[list[list[str]]], dict[str, list[Task]], int]:
    """The composites of every site tree, its units by site and phase (units[site][phase] = unit ids), each unit's
    leaves (more than one for a hidden group, up to `hidden_target` hidden leaves in all) and the hidden count."""
    per_site = [cfg.nodes // cfg.sites] * cfg.sites
    for k in rng.choice(cfg.sites, size=cfg.nodes % cfg.sites, replace=False).tolist():
        per_site[k] += 1
    for _ in range(cfg.sites):
        a, b = rng.integers(cfg.sites, size=2).tolist()
        if a != b and per_site[a] > 8:
            per_site[a] -= 1
            per_site[b] += 1
    tasks: list[Task] = []
    units: list[list[list[str]]] = []
    members: dict[str, list[Task]] = {}
    hidden_count = 0
    for k, tree in enumerate(trees):
        srect = site_rects[k]
        tasks.append(Task(id=tree, tree=tree, parent=None, kind="composite", label=f"site {k + 1}", zone=f"site_{k + 1}",
                          site=(r2(srect.center()[0]), r2(srect.center()[1]))))
        extra = rng.multinomial(per_site[k] - 5, np.asarray(PHASE_WEIGHT) / sum(PHASE_WEIGHT)).tolist()
        site_units: list[list[str]] = []
        for q, phase in enumerate(PHASES):
            comp = f"{tree}.{phase}"
            tasks.append(Task(id=comp, tree=tree, parent=tree, kind="composite", label=f"{phase} site {k + 1}"))
            leaves = [_leaf(rng, cfg, k, comp, phase, j, srect, depots, blocked, fleet) for j in range(1 + extra[q])]
            phase_units, grouped = _units(rng, q, comp, leaves, members, hidden_target - hidden_count)
            hidden_count += grouped
            site_units.append(phase_units)
        units.append(site_units)
    return tasks, units, members, hidden_count


def _leaf(rng: np.random.Generator, cfg: Config, k: int, comp: str, phase: str, j: int, srect: Rect,
          depots: dict[str, Rect], blocked: npt.NDArray[np.bool_], fleet: tuple[Robot, ...]) -> Task:
    """Leaf j of phase composite `comp` of site k: a kind of that phase, its work and energy drawn around nominal."""
    lname, caps, work, energy, where, res = KINDS[phase][int(rng.integers(len(KINDS[phase])))]
    rect = srect if where == "site" else depots[where]
    resources: tuple[str, ...] = ()
    if res == "crane":
        resources = (f"crane_{(k + j) % cfg.cranes + 1}",)
    elif res == "mixer":
        resources = (f"mixer_{(k + j) % cfg.mixers + 1}",)
    elif res is not None:
        resources = (res,)
    return Task(
        id=f"{comp}.{j + 1:02d}", tree=comp.split(".")[0], parent=comp, kind="executable", label=f"{lname} site {k + 1}",
        capabilities=tuple(sorted(caps)), work=r2(work * rng.uniform(0.8, 1.25)),
        energy=r2(energy * rng.uniform(0.8, 1.25)), resources=resources,
        zone=f"site_{k + 1}" if where == "site" else where, site=free_point(rng, rect, blocked, CELL),
        candidates=candidates(caps, fleet),
    )


def _units(rng: np.random.Generator, q: int, comp: str, leaves: list[Task], members: dict[str, list[Task]],
           hidden_left: int) -> tuple[list[str], int]:
    """Group the phase's leaves into units (2-3 adjacent leaves hidden under one placeholder, past the survey phase,
    while `hidden_left` allows), recorded in `members`; the unit ids and the number of leaves hidden."""
    phase_units: list[str] = []
    grouped = 0
    j = 0
    while j < len(leaves):
        g = int(rng.integers(2, 4))
        if q > 0 and len(leaves) - j >= 2 and grouped < hidden_left and rng.random() < 0.5:
            g = min(g, len(leaves) - j, hidden_left - grouped)
            if g >= 2:
                uid = f"{comp}.g{j + 1:02d}"
                members[uid] = leaves[j:j + g]
                grouped += g
                phase_units.append(uid)
                j += g
                continue
        members[leaves[j].id] = [leaves[j]]
        phase_units.append(leaves[j].id)
        j += 1
    return phase_units, grouped


def _preds(rng: np.random.Generator, cfg: Config, units: list[list[list[str]]], members: dict[str, list[Task]]
           ) -> dict[str, list[str]]:
    """Each unit's predecessors: one or two units of the previous phase of its site, then the cross-tree edges."""
    preds: dict[str, list[str]] = {u: [] for u in members}
    for site_units in units:
        for q in range(1, len(PHASES)):
            for u in site_units[q]:
                prev = site_units[q - 1]
                m = min(len(prev), int(rng.integers(1, 3)))
                preds[u] = sorted(prev[i] for i in rng.choice(len(prev), size=m, replace=False).tolist())
    n_cross = round(1.5 * cfg.sites)
    made = 0
    for _ in range(20 * n_cross):
        if made >= n_cross:
            break
        a, b = rng.choice(cfg.sites, size=2, replace=False).tolist()
        p = int(rng.integers(1, 3))
        q = int(rng.integers(p + 1, len(PHASES)))
        src = units[a][p][int(rng.integers(len(units[a][p])))]
        dst = units[b][q][int(rng.integers(len(units[b][q])))]
        if src not in preds[dst]:
            preds[dst] = sorted((*preds[dst], src))
            made += 1
    return preds


def _ground(rng: np.random.Generator, members: dict[str, list[Task]], preds: dict[str, list[str]], zones: list[Zone],
            blocked: npt.NDArray[np.bool_], fleet: tuple[Robot, ...], n_unknown: int, tasks: list[Task]
            ) -> list[Grounding]:
    """Append every unit's task to `tasks` (`n_unknown` single leaves not grounded at start, each hidden group as a
    placeholder); the groundings that reveal their truth."""
    groundings: list[Grounding] = []
    singles = [u for u in members if len(members[u]) == 1]
    n_single_unknown = min(len(singles), n_unknown)
    unknown_singles = set(np.asarray(singles)[rng.choice(len(singles), size=n_single_unknown, replace=False)].tolist())
    for u, leaves in members.items():
        if len(leaves) == 1:
            t = msgspec.structs.replace(leaves[0], preds=tuple(preds[u]))
            if u in unknown_singles:
                t = _unknown_leaf(rng, t, zones, blocked, fleet, groundings)
            tasks.append(t)
        else:
            tasks.append(_hidden_group(rng, u, leaves, tuple(preds[u]), groundings))
    return groundings


def _unknown_leaf(rng: np.random.Generator, t: Task, zones: list[Zone], blocked: npt.NDArray[np.bool_],
                  fleet: tuple[Robot, ...], groundings: list[Grounding]) -> Task:
    """The leaf as the governor first sees it (at its zone's centre, not grounded); its truth appended to
    `groundings`, revealed by sensing its site or, sometimes, by its first predecessor finishing."""
    zrect = next(z.rect for z in zones if z.id == t.zone)
    caps = t.capabilities
    if caps == ("haul",) and rng.random() < 0.3:
        caps = ("haul", "lift")
    site = free_point(rng, zrect, blocked, CELL)
    true = msgspec.structs.replace(
        t, work=r2(t.work * rng.uniform(0.7, 1.8)), energy=r2(t.energy * rng.uniform(0.8, 1.5)),
        site=site, capabilities=caps, candidates=candidates(caps, fleet), grounded_at_start=False,
    )
    c = zrect.center()
    t = msgspec.structs.replace(t, site=(r2(c[0]), r2(c[1])), grounded_at_start=False)
    if t.preds and rng.random() < 0.3:
        groundings.append(Grounding(node=t.id, trigger="outcome", trigger_node=t.preds[0], outcome="done", attrs=true))
    else:
        groundings.append(Grounding(node=t.id, trigger="sense", site=site, attrs=true))
    return t


def _hidden_group(rng: np.random.Generator, u: str, leaves: list[Task], preds: tuple[str, ...],
                  groundings: list[Grounding]) -> Task:
    """The placeholder the governor sees for hidden group `u`; the grounding that expands it into a composite of
    its leaves (chained in order) appended to `groundings`."""
    first = leaves[0]
    children: list[Task] = []
    for i, leaf in enumerate(leaves):
        cp = preds if i == 0 else (children[-1].id,)
        children.append(msgspec.structs.replace(leaf, id=f"{u}.{i + 1}", parent=u, preds=cp, grounded_at_start=False))
    placeholder = Task(
        id=u, tree=first.tree, parent=first.parent, kind="executable", label=first.label,
        preds=preds, capabilities=first.capabilities,
        work=r2(sum(c.work for c in children) * rng.uniform(0.4, 0.8)), energy=first.energy,
        resources=first.resources, zone=first.zone, site=first.site, candidates=first.candidates,
        grounded_at_start=False,
    )
    as_composite = Task(id=u, tree=first.tree, parent=first.parent, kind="composite", label=f"{first.label} (expanded)",
                        preds=preds, zone=first.zone, site=first.site, grounded_at_start=False)
    groundings.append(Grounding(node=u, trigger="sense", site=first.site, attrs=as_composite, children=tuple(children)))
    return placeholder


def _delay(rng: np.random.Generator, tasks: list[Task], horizon: int) -> None:
    """Give about 8% of the executable tasks an earliest start tick."""
    for t in list(tasks):
        if t.kind == "executable" and rng.random() < 0.08:
            i = tasks.index(t)
            tasks[i] = msgspec.structs.replace(t, earliest=int(rng.integers(horizon // 20, horizon // 3)))


def _terrain(rng: np.random.Generator, seed: int, cfg: Config, base: Rect, depots: dict[str, Rect],
             hidden: list[Obstacle]) -> tuple[Terrain, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """The true terrain, the surveyed discs (base, depots, three survey points) and the survey's suspect cells."""
    shape = (cfg.cells, cfg.cells)
    truth_terrain = make_terrain(rng, shape, base_e=120.0, span_e=120.0, base_t=0.8, span_t=0.8,
                                 strips=2 + cfg.sites // 8, strip_factor=3.0, coarse=6)
    c0 = base.center()
    centers = [(c0[0] / CELL, c0[1] / CELL)] + [(r.center()[0] / CELL, r.center()[1] / CELL) for r in depots.values()]
    centers += [(rng.uniform(0, cfg.cells), rng.uniform(0, cfg.cells)) for _ in range(3)]
    surveyed = disc_mask(shape, centers[:1], 0.3 * cfg.cells) | disc_mask(shape, centers[1:], 0.12 * cfg.cells)
    # a survey flags where hidden obstacles may lie, false alarms included: not surveyed, raised σ (sim2d.terrain)
    suspect = survey_suspects(seed, shape, [rect_mask([o.rect], shape, CELL) for o in hidden])
    return truth_terrain, surveyed & ~suspect, suspect
