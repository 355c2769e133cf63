"""Is this ledger's declaration the regenerated scenario's? The independent auditor (replay.auditor.auditor) judges a
ledger against truth regenerated from its declaration, so the whole declaration must be that scenario's: name,
seed and stress (0 when the declaration carries none), the hazard mode, the tick length, every robot's declared parameters, every node
(parent, tree, kind, predecessors, anchor and, when declared grounded, its attributes), the resources, the prior
world (grids, known obstacles, surveyed cells) and the declared site schedule (every window's cells, start and end:
in "declared" hazard mode exactly the scenario's schedule, in "sensed" mode no window at all).
A ledger of another scenario, seed or stress level differs in at least one of them and is refused with the first
differences named, never audited against the wrong truth."""

from __future__ import annotations

import math

import numpy as np

from governor.events import HAZARD_MODES, MissionDeclared, hazards_of, stress_of
from governor.model import Attributes, NodeSpec, RobotSpec, grid_from_array
from replay.errors import AuditError
from sim2d import Robot, Scenario, Task, known_blocked
from sim2d.scenario import rect_mask

_SHOWN = 3


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, int | float) and isinstance(b, int | float) and math.isclose(a, b, rel_tol=1e-12)
    return a == b


def _fields(out: list[str], what: str, pairs: dict[str, tuple[object, object]]) -> None:
    for name, (got, want) in pairs.items():
        if not _same(got, want):
            out.append(f"{what} {name} {got!r} (scenario: {want!r})")


def _robot(out: list[str], d: RobotSpec, r: Robot) -> None:
    _fields(out, f"robot {r.id}", {
        "caps": (tuple(sorted(d.caps)), tuple(sorted(r.capabilities))), "power": (d.power, r.power),
        "capacity": (d.capacity, r.energy_capacity), "reserve": (d.reserve, r.energy_reserve),
        "eta_e": (d.eta_e, r.eta_e), "eta_t": (d.eta_t, r.eta_t), "x": (d.x, float(r.start[0])),
        "y": (d.y, float(r.start[1])), "sensor_radius": (d.sensor_radius, r.sensor_radius),
    })


def _attrs(out: list[str], what: str, a: Attributes, t: Task) -> None:
    site = t.site or (0.0, 0.0)
    _fields(out, what, {
        "x": (a.x, float(site[0])), "y": (a.y, float(site[1])), "caps": (tuple(sorted(a.caps)),
                                                                          tuple(sorted(t.capabilities))),
        "work": (a.work, float(t.work)), "energy": (a.energy, float(t.energy)),
        "resources": (tuple(sorted(a.resources)), tuple(sorted(t.resources))),
    })


def _node(out: list[str], d: NodeSpec, t: Task) -> None:
    anchor = d.contract.anchor
    earliest = anchor.earliest if anchor is not None else None
    deadline = anchor.deadline if anchor is not None else None
    _fields(out, f"node {t.id}", {
        "parent": (d.parent, t.parent), "tree": (d.tree, t.tree), "executable": (d.executable, t.kind == "executable"),
        "preds": (tuple(d.preds), tuple(t.preds)), "earliest": (earliest or 0, t.earliest or 0),
        "deadline": (deadline, t.deadline), "grounded": (d.attrs is not None, t.grounded_at_start and
                                                         t.kind == "executable"),
    })
    if d.attrs is not None:
        _attrs(out, f"node {t.id}", d.attrs, t)


def _ids(out: list[str], what: str, got: list[str], want: list[str]) -> bool:
    if sorted(got) == sorted(want):
        return True
    extra, missing = sorted(set(got) - set(want)), sorted(set(want) - set(got))
    out.append(f"{what}: declared but not in the scenario {extra[:_SHOWN]}, missing {missing[:_SHOWN]}")
    return False


def _world(out: list[str], decl: MissionDeclared, scn: Scenario) -> None:
    w = decl.world
    if w is None:
        out.append("world: none declared")
        return
    for name, got, values in (("mu_e", w.mu_e, scn.prior.mu_e), ("sigma_e", w.sigma_e, scn.prior.sigma_e),
                              ("mu_t", w.mu_t, scn.prior.mu_t), ("sigma_t", w.sigma_t, scn.prior.sigma_t)):
        want = grid_from_array(values, scn.cell_m)
        if (got.width, got.height, got.data) != (want.width, want.height, want.data) or not _same(got.cell_m,
                                                                                                 want.cell_m):
            out.append(f"world {name} grid differs from the scenario's prior")
    width = scn.grid_shape[1]
    blocked = sorted(int(cy * width + cx) for cy, cx in zip(*known_blocked(scn).nonzero(), strict=True))
    if sorted(w.blocked) != blocked:
        out.append(f"world blocked: {len(w.blocked)} declared obstacle cells (scenario: {len(blocked)})")
    if w.surveyed is not None:
        surveyed = np.flatnonzero(scn.surveyed.ravel() > 0.5).tolist()
        if sorted(w.surveyed) != surveyed:
            out.append(f"world surveyed: {len(w.surveyed)} cells (scenario: {len(surveyed)})")


def _windows(out: list[str], decl: MissionDeclared, scn: Scenario) -> None:
    width = scn.grid_shape[1]
    want = set()
    mode = hazards_of(decl)
    if mode not in HAZARD_MODES:
        out.append(f"mission hazards {mode!r} (known: {', '.join(HAZARD_MODES)})")
    for f in scn.faults if mode == "declared" else ():
        if f.kind == "hazard" and f.rect is not None and f.lifetime is not None:
            mask = rect_mask([f.rect], scn.grid_shape, scn.cell_m)
            cells = tuple(sorted(int(cy * width + cx) for cy, cx in zip(*mask.nonzero(), strict=True)))
            if cells:
                want.add((cells, f.tick, f.tick + f.lifetime))
    got = {(tuple(sorted(c.scope.cells)), c.since, c.until) for c in decl.constraints
           if c.type == "keepout" and c.guard == "window"}
    if got != want:
        out.append(f"site schedule ({mode} hazards): {len(got)} declared windows, {len(got - want)} not the "
                   f"scenario's ({len(want)} to declare, {len(want - got)} not declared)")


def declaration_differences(decl: MissionDeclared, scn: Scenario) -> list[str]:
    """Every way the declaration differs from the scenario (empty: it is the scenario's)."""
    out: list[str] = []
    _fields(out, "mission", {"scenario": (decl.scenario, scn.name), "seed": (decl.seed, scn.seed),
                             "stress": (stress_of(decl), float(scn.stress)), "tick_s": (decl.params.tick_s, scn.tick_s)})
    if _ids(out, "robots", [r.id for r in decl.robots], [r.id for r in scn.robots]):
        robots = {r.id: r for r in scn.robots}
        for d in decl.robots:
            _robot(out, d, robots[d.id])
    if _ids(out, "nodes", [n.id for n in decl.nodes], [t.id for t in scn.tasks]):
        tasks = {t.id: t for t in scn.tasks}
        for n in decl.nodes:
            _node(out, n, tasks[n.id])
    _ids(out, "resources", [r.id for r in decl.resources], list(scn.resources))
    _world(out, decl, scn)
    _windows(out, decl, scn)
    return out


def check_declaration(decl: MissionDeclared, scn: Scenario) -> None:
    """AuditError naming the first differences when the declaration is not the scenario's."""
    diff = declaration_differences(decl, scn)
    if diff:
        more = f"; and {len(diff) - _SHOWN} more" if len(diff) > _SHOWN else ""
        raise AuditError(
            f"the declared mission is not scenario {scn.name!r} seed {scn.seed} stress {scn.stress:g} "
            f"({hazards_of(decl)} hazards): "
            + "; ".join(diff[:_SHOWN]) + more
        )
