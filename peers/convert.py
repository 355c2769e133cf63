"""From the world's vocabulary (sim2d) to the governor's (events, node specs, observations), id-preserving: a node,
robot or resource keeps its sim2d id on the ledger, so an auditor can match ledger records to scenario truth.

Cells: the governor numbers a cell (cx, cy) as cy * width + cx; sim2d uses (cx, cy) tuples. Ungrounded tasks are
declared without attributes (the governor must not see the prior guess as fact) but with their expected site as a
`site_hint`, so a survey can be sent there. A task's zone becomes one of its contract zones."""

from __future__ import annotations

from collections.abc import Sequence

import msgspec
import numpy as np

from governor import keyspace as keys
from governor.events import HAZARD_MODES, MissionDeclared, Params, SiteSeen
from governor.model import (
    Anchor,
    Attributes,
    BlackboardMode,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    ResourceSpec,
    RobotSpec,
    WorldSpec,
    grid_from_array,
)
from governor.proposals import PredEdge
from sim2d import SIZED, Grounding, Scenario, Task, known_blocked
from sim2d.scenario import rect_mask
from sim2d.terrain import sensor_noise


def mission_id(scenario: str, seed: int, method: str) -> str:
    return f"{scenario}-{seed}-{method}".replace(".", "_")


def cell_index(width: int, cell: tuple[int, int]) -> int:
    return cell[1] * width + cell[0]


def cell_pair(width: int, index: int) -> tuple[int, int]:
    return (index % width, index // width)


def attributes(task: Task) -> Attributes:
    site = task.site or (0.0, 0.0)
    return Attributes(x=float(site[0]), y=float(site[1]), caps=tuple(sorted(task.capabilities)), work=float(task.work),
                      energy=float(task.energy), resources=tuple(sorted(task.resources)))


def node_spec(task: Task, *, grounded: bool) -> NodeSpec:
    """The governor's view of a task: attributes only if grounded."""
    anchor = None
    if task.earliest is not None or task.deadline is not None:
        anchor = Anchor(earliest=task.earliest or 0, deadline=task.deadline)
    contract = Contract(
        candidates=tuple(sorted(task.candidates)),
        anchor=anchor,
        zones=(task.zone,) if task.zone else (),
        summary=task.label,
        site_hint=None if grounded or task.site is None else (float(task.site[0]), float(task.site[1])),
    )
    executable = task.kind == "executable"
    return NodeSpec(
        id=task.id,
        parent=task.parent,
        tree=task.tree,
        executable=executable,
        preds=tuple(task.preds),
        contract=contract,
        attrs=attributes(task) if executable and grounded else None,
        expandable=executable and not grounded,
    )


def declare(scn: Scenario, method: str, *, beta: float = 1.0, gamma: float = 1.0, epoch_ticks: int = 20,
            max_epochs: int = 1500, sources: Sequence[str] = (), blackboard: BlackboardMode = BlackboardMode.GOVERNED,
            hazards: str = "declared") -> MissionDeclared:
    """The mission declaration of a scenario: initial forest, team, resources, prior belief, known obstacles, the
    robots' terrain sensor noise (sim2d.terrain.sensor_noise), the proposal sources (participant ids, none a robot's) that answer every lockstep epoch, and the blackboard mode
    it is folded with (FLAT is declared, GOVERNED left unset). The scenario's stress level is declared with it
    (the field is left unset at stress 0), and so is the robot count of a sized scenario (unset for the others). With `hazards="declared"` the site's hazard schedule is declared
    (`site_notices`); with "sensed" it is not, and the mission learns of a hazard only when a robot reports it.
    ValueError for a source id that is not a valid participant id or names a robot, or an unknown hazard mode."""
    if hazards not in HAZARD_MODES:
        raise ValueError(f"hazards must be one of {', '.join(HAZARD_MODES)}, not {hazards!r}")
    bad = [s for s in sources if not keys.valid_id(s) or any(r.id == s for r in scn.robots)]
    if bad:
        raise ValueError(f"a proposal source must be a participant id (1-64 letters, digits, '_' or '-') that names "
                         f"no robot: {', '.join(map(repr, bad))}")
    width = scn.grid_shape[1]
    blocked = known_blocked(scn)
    cells = tuple(int(cy * width + cx) for cy, cx in zip(*blocked.nonzero(), strict=True))
    surveyed = scn.surveyed.ravel() > 0.5
    noise = sensor_noise(scn.prior)
    prior, cm = scn.prior, scn.cell_m
    world = WorldSpec(mu_e=grid_from_array(prior.mu_e, cm), sigma_e=grid_from_array(prior.sigma_e, cm),
                      mu_t=grid_from_array(prior.mu_t, cm), sigma_t=grid_from_array(prior.sigma_t, cm),
                      blocked=cells,
                      surveyed=tuple(int(c) for c in np.flatnonzero(surveyed)), sensor_sigma_e=noise[0],
                      sensor_sigma_t=noise[1])
    robots = tuple(
        RobotSpec(id=r.id, caps=tuple(sorted(r.capabilities)), power=r.power, capacity=r.energy_capacity,
                  reserve=r.energy_reserve, eta_e=r.eta_e, eta_t=r.eta_t, x=float(r.start[0]), y=float(r.start[1]),
                  sensor_radius=r.sensor_radius)
        for r in scn.robots
    )
    zones = {z.id: z for z in scn.zones}
    resources = tuple(
        ResourceSpec(id=res, kind=next((z.kind for z in zones.values() if z.resource == res), "resource"),
                     zone=next((z.id for z in zones.values() if z.resource == res), None))
        for res in scn.resources
    )
    nodes = tuple(node_spec(t, grounded=t.grounded_at_start) for t in scn.tasks)
    params = Params(beta=beta, gamma=gamma, epoch_ticks=epoch_ticks, tick_s=scn.tick_s, max_epochs=max_epochs)
    return MissionDeclared(mission=mission_id(scn.name, scn.seed, method), scenario=scn.name, seed=scn.seed,
                           method=method, params=params, nodes=nodes, robots=robots, resources=resources, world=world,
                           constraints=site_notices(scn) if hazards == "declared" else (),
                           sources=tuple(sorted(set(sources))) or msgspec.UNSET,
                           blackboard=BlackboardMode.FLAT if blackboard is BlackboardMode.FLAT else msgspec.UNSET,
                           stress=float(scn.stress) if scn.stress else msgspec.UNSET,
                           hazards=msgspec.UNSET if hazards == "declared" else hazards,
                           robot_count=len(scn.robots) if scn.name in SIZED else msgspec.UNSET)


def site_notices(scn: Scenario) -> tuple[Constraint, ...]:
    """The site's exclusion schedule, declared with the mission: every scheduled hazard (a blasting or lift window on
    the construction site, a spill or maintenance cordon in the factory) is a keepout candidate with guard "window"
    over [tick, tick + lifetime). The governor admits each as verified-hard when its window opens, never before;
    robots still sense and report the hazard itself. Unscheduled disturbances (path blocks, breakdowns, hidden
    obstacles) are not announced."""
    width = scn.grid_shape[1]
    out = []
    for f in scn.faults:
        if f.kind != "hazard" or f.rect is None or f.lifetime is None:
            continue
        mask = rect_mask([f.rect], scn.grid_shape, scn.cell_m)
        cells = tuple(sorted(int(cy * width + cx) for cy, cx in zip(*mask.nonzero(), strict=True)))
        if cells:
            out.append(Constraint(id=f"notice-{f.id}", type="keepout", scope=ConstraintScope(cells=cells),
                                  guard="window", since=f.tick, until=f.tick + f.lifetime, check="site-notice",
                                  source="site-ops", status=ConstraintStatus.CANDIDATE,
                                  evidence=(f"site schedule: {f.id}",), safety_critical=True))
    return tuple(out)


def site_observation(g: Grounding) -> SiteSeen:
    """A grounding the world revealed, as the observation a robot reports."""
    attrs = None
    if g.attrs is not None and g.attrs.kind == "executable":
        attrs = attributes(g.attrs)
    children = tuple(node_spec(t, grounded=True) for t in g.children)
    return SiteSeen(node=g.node, attrs=attrs, expansion=children,
                    add_preds=tuple(PredEdge(node=n, pred=p) for n, p in g.add_preds))

