"""A robot peer's logic, sans-I/O: it learns the mission from the ledger, simulates only its own body in the true
static map (a one-robot sim2d World regenerated from the declared scenario and seed), executes its committed
trace, senses, and answers each epoch with one report: feedback (pose, energy, status, progress, started /
completed / failed nodes, observations) and bids.

Its view of the mission comes only from ledger events (DESIGN rule 10: it never reads the governor's state):
node attributes from the declaration and groundings, its own and the other robots' committed work from commits
and transitions, other robots' poses and the obstacles anyone reported from recorded feedback, hard keepouts
from constraint events. Bids (appendix): for frontier nodes it can serve — alone, or with the cheapest idle
partner that covers the missing capabilities — it plans on its BELIEF map (μ + βσ of the prior updated by every
recorded terrain measurement, known obstacles, hard keepouts) and proposes the assignment with its travel claims,
priced and timed by governor.derive.cost (B(C, v) = Σ E_trav + γ τ_v^C over the predicted interval), the same rule every
other proposal source uses. It measures the terrain it senses and reports each cell once (peers/robot/terrain_belief.py).

The belief-map cost grid comes from a sim2d GridCache: the robot's own by default, or one shared with the other
robots of an in-process mission (the same belief gives the same grid, so each search is made once for all).

Answers are kept per epoch, so a repeated epoch event (a restarted governor asking again) gets the same answer
and never a second physics step. Randomness, if any, comes from a numpy Generator seeded from (seed, robot id).

`t_bids` sums the CPU time of this robot's thread spent planning bids (physics and feedback excluded): the
robot's share of a mission's proposal time. CPU time, not wall-clock, because in-process robots are threads of
one interpreter and each one's wall-clock would also count the turns the others took."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from governor.events import (BranchBlocked, ClearSeen, Committed, ConstraintAdmitted, ConstraintChanged, EpochStarted,
                             Event, FeedbackRecorded, HazardSeen, MissionDeclared, MissionEnded, NodeGrounded,
                             NodeTransitioned, Observation, ObstacleSeen, RobotLost)
from governor.derive.cost import exec_energy, quote, to_ticks
from governor.messages import Report
from governor.model import Anchor, Attributes, ConstraintStatus, Contract, NodeSpec, RobotStatus, Trigger
from governor.proposals import ForestDelta, Proposal, ProposalKind, TraceEntry, TravelClaim, assignment
from peers.convert import cell_index, site_observation
from peers.robot.terrain_belief import TerrainBelief
from sim2d import NoPath, Scenario
from sim2d.planner import CostGrid, GridCache
from sim2d.scenario import cell_of, rect_mask
from sim2d.world.world import Event as WorldEvent
from sim2d.world.world import Observation as WorldObservation
from sim2d.world.world import World

_ENDS = (Trigger.COMPLETE, Trigger.FAIL, Trigger.RELEASE)


@dataclass
class _Job:
    """One committed action of this robot: go along `path`, then work on `node` with the coalition's power."""

    node: str
    start: int
    path: tuple[int, ...]
    power: float
    begun: bool = False
    arrived: bool = False


@dataclass
class _Other:
    x: float
    y: float
    busy: set[str]
    lost: bool = False
    broken: bool = False


class RobotPeer:
    """The logic of one robot peer (feed it ledger events; ask it for epoch answers)."""

    def __init__(self, robot_id: str, decl: MissionDeclared, scn: Scenario, *, bids_per_epoch: int = 3,
                 grids: GridCache | None = None) -> None:
        self.id = robot_id
        self.decl = decl
        self.scn = scn
        self.params = decl.params
        self.spec = next(r for r in decl.robots if r.id == robot_id)
        self.specs = {r.id: r for r in decl.robots}
        self.world = World(scn, [robot_id])
        self.width = scn.grid_shape[1]
        self.attrs: dict[str, Attributes | None] = {n.id: n.attrs for n in decl.nodes}
        self.candidates: dict[str, tuple[str, ...]] = {n.id: n.contract.candidates for n in decl.nodes}
        self.anchors: dict[str, Anchor] = {n.id: n.contract.anchor for n in decl.nodes if n.contract.anchor}
        self.others = {r.id: _Other(r.x, r.y, set()) for r in decl.robots}
        self.blocked = set(decl.world.blocked) if decl.world else set()
        self.keepouts: dict[str, tuple[int, ...]] = {}
        self._pending_keepouts: dict[str, tuple[int, ...]] = {  # declared windows: hard once the governor opens them
            c.id: c.scope.cells for c in decl.constraints if c.type == "keepout"}
        self.jobs: list[_Job] = []
        self.answers: dict[int, Report] = {}
        self.bids_per_epoch = bids_per_epoch
        self.rng = np.random.default_rng([decl.seed, int.from_bytes(robot_id.encode(), "little") % (2**32)])
        self.ended = self.lost = False
        self.t_bids = 0.0  # seconds of bid planning (never on the ledger): proposal time, not decision time
        self._grids = grids if grids is not None else GridCache(size=1)
        self._grid: CostGrid | None = None
        self._grid_key: tuple[int, int, tuple[int, int]] | None = None
        self._reported_sites: set[str] = set()
        self.terrain = TerrainBelief(robot_id, decl, scn)  # what it measured and reports; the belief it bids on
        self._epoch_seq: dict[int, int] = {}
        self._pending_obs: list[Observation] = []
        surveyed = decl.world.surveyed if decl.world is not None else None
        self.surveyed: set[int] | None = None if surveyed is None else set(surveyed)
        self.sensed: set[int] = set()  # cells anyone (this robot included) reported sensed free
        self._pending_clear: set[int] = set()
        self._sense_key: tuple[int, int] | None = None  # (cell, blocking version) of the last sensing
        self.parents: dict[str, str | None] = {n.id: n.parent for n in decl.nodes}
        self.scouting: dict[str, str] = {}  # scout node -> the node it scouts for
        self._done: list[str] = []
        self._failed: list[str] = []
        self._started: list[str] = []

    # -- the ledger ------------------------------------------------------------------------------------------

    def on_event(self, event: Event, seq: int) -> None:
        """Update this robot's view from one ledger event (at ledger position `seq`)."""
        match event:
            case EpochStarted():
                self._epoch_seq[event.epoch] = seq
            case Committed():
                self._on_commit(event)
            case NodeTransitioned():
                if event.trigger in _ENDS:
                    self._drop(event.node)
            case NodeGrounded():
                if event.node in self.attrs:
                    self.attrs[event.node] = event.attrs
                for spec in event.expansion:
                    self.parents[spec.id] = spec.parent
                    self.attrs[spec.id] = spec.attrs
                    self.candidates[spec.id] = spec.contract.candidates
                    if spec.contract.anchor is not None:
                        self.anchors[spec.id] = spec.contract.anchor
            case FeedbackRecorded():
                o = self.others.get(event.robot)
                if o is not None:
                    o.x, o.y, o.broken = event.x, event.y, event.status is RobotStatus.BROKEN
                self.terrain.on_feedback(event)
                for ob in event.observations:
                    if isinstance(ob, ObstacleSeen):
                        self.blocked.update(ob.cells)
                    elif isinstance(ob, ClearSeen):
                        self.sensed.update(ob.cells)
            case ConstraintAdmitted():
                if event.constraint.type == "keepout":
                    self._pending_keepouts[event.constraint.id] = event.constraint.scope.cells
            case ConstraintChanged():
                cells = self._pending_keepouts.get(event.id)
                if event.status is ConstraintStatus.VERIFIED_HARD and cells is not None:
                    self.keepouts[event.id] = cells
                elif event.status in (ConstraintStatus.EXPIRED, ConstraintStatus.REJECTED):
                    self.keepouts.pop(event.id, None)
            case RobotLost():
                if event.robot in self.others:
                    self.others[event.robot].lost = True
                if event.robot == self.id:
                    self.lost = True
            case BranchBlocked():
                for n in event.nodes:
                    self._drop(n)
            case MissionEnded():
                self.ended = True

    def _on_commit(self, c: Committed) -> None:
        for spec in c.delta_f.insert:
            self.parents[spec.id] = spec.parent
            self.attrs[spec.id] = spec.attrs
            if spec.id.startswith("scout."):
                self.scouting[spec.id] = spec.id[len("scout."):].rsplit(".", 1)[0]
            self.candidates[spec.id] = spec.contract.candidates
        for ch in c.delta_f.changes:
            if ch.trigger in (Trigger.RELEASE, Trigger.RETRY, Trigger.BLOCK, Trigger.ABANDON):
                self._drop(ch.node)
        for rem in c.delta_b.trace_remove:
            if rem.robot == self.id:
                self._drop_mine(rem.node)
            elif rem.robot in self.others:
                self.others[rem.robot].busy.discard(rem.node)
        power = sum(self.specs[r].power for r in c.coalition if r in self.specs)
        for add in c.delta_b.trace_add:
            if add.robot == self.id:
                self._add_job(add.entry, power)
            elif add.robot in self.others:
                self.others[add.robot].busy.add(add.entry.node)

    def _add_job(self, entry: TraceEntry, power: float) -> None:
        self.jobs.append(_Job(node=entry.node, start=entry.start, path=entry.path, power=power or self.spec.power))
        self.jobs.sort(key=lambda j: (j.start, j.node))

    def _drop(self, node: str) -> None:
        self.scouting.pop(node, None)
        self._drop_mine(node)
        for o in self.others.values():
            o.busy.discard(node)

    def _drop_mine(self, node: str) -> None:
        for j in list(self.jobs):
            if j.node == node:
                if j.begun:
                    self.world.stop(self.id)
                self.jobs.remove(j)

    # -- the epoch ---------------------------------------------------------------------------------------------

    def answer(self, epoch: int, tick: int, frontier: tuple[str, ...]) -> Report:
        """This robot's report for `epoch` (computed once; repeated asks get the same report)."""
        if epoch in self.answers:
            return self.answers[epoch]
        status = self._simulate_to(tick)
        x, y = self.world.pose(self.id)
        terrain = self.terrain.take()
        current = next((j for j in self.jobs if j.begun), None)
        fb = FeedbackRecorded(
            epoch=epoch, robot=self.id, tick=tick, x=round(x, 6), y=round(y, 6),
            energy=round(self.world.energy(self.id), 6), status=status, node=current.node if current else None,
            progress=0.0, started=tuple(sorted(set(self._started))), completed=tuple(sorted(set(self._done))),
            failed=tuple(sorted(set(self._failed))),
            observations=tuple(self._pending_obs)
            + ((ClearSeen(cells=tuple(sorted(self._pending_clear))),) if self._pending_clear else ())
            + ((terrain,) if terrain is not None else ()),
        )
        self.sensed |= self._pending_clear
        self._started, self._done, self._failed, self._pending_obs = [], [], [], []
        self._pending_clear = set()
        t0 = time.thread_time()  # this thread's CPU: in-process robots share one interpreter (see t_bids)
        bids = () if status is RobotStatus.BROKEN or self.lost else self._bids(epoch, tick, frontier, (x, y))
        self.t_bids += time.thread_time() - t0
        report = Report(epoch=epoch, feedback=fb, bids=bids)
        self.answers[epoch] = report
        return report

    def _simulate_to(self, tick: int) -> RobotStatus:
        rid = self.id
        if self.world.tick == 0:
            self._sense_clear()
        while self.world.tick < tick:
            self._start_next()
            wake = tick if not self.jobs or self.jobs[0].begun else min(tick, max(self.jobs[0].start, self.world.tick))
            quiet = self.world.quiet_until(wake)
            if quiet > self.world.tick:  # nothing moves, works, senses anew or breaks until then: jump
                self._sense_clear()  # what the skipped even ticks would have sensed (the same cells, all quiet)
                self.world.skip_to(quiet)
                continue
            for item in self.world.step():
                self._handle(item)
            if self.world.tick % 2 == 0:
                self._sense_clear()
        if self.world.is_down(rid):
            return RobotStatus.BROKEN
        job = next((j for j in self.jobs if j.begun), None)
        if job is None:
            return RobotStatus.IDLE
        return RobotStatus.WORKING if job.arrived else RobotStatus.MOVING

    def _sense_clear(self) -> None:
        """Cells within the sensor radius that are free now become known (reported once, as `clear`) and are
        measured (each reported once by this robot, as `terrain`: peers/robot/terrain_belief.py).

        The sensed disc is centred on the centre of the robot's current cell, not on its exact pose
        (`World.free_cells_near`), so what it returns depends only on that cell and on the world's dynamic blocking:
        while both are unchanged since the last call, every cell it would return is already known (pending, sensed
        or surveyed) and measured, and the call is skipped. Each cell reported is truly free when it was sensed."""
        key = (self.world.cell_index(self.id), self.world.blocking_version)
        if key == self._sense_key:
            return
        self._sense_key = key
        new = set(self.world.free_cells_near(self.id))
        self.terrain.sense(new)
        if self.surveyed is None:
            return
        new -= self.surveyed
        new -= self.sensed
        self._pending_clear |= new

    def _known(self, c: int) -> bool:
        return self.surveyed is None or c in self.surveyed or c in self.sensed or c in self._pending_clear

    def _start_next(self) -> None:
        if not self.jobs or self.world.is_down(self.id) or any(j.begun for j in self.jobs):
            return
        job = self.jobs[0]
        if job.start > self.world.tick:
            return
        job.begun = True
        self._started.append(job.node)
        cells = [(c % self.width, c // self.width) for c in job.path]
        here = self._cell(*self.world.pose(self.id))
        if len(cells) > 1 and cells[0] == (here % self.width, here // self.width):
            self.world.drive(self.id, cells[1:])
        elif cells and cells[-1] != (here % self.width, here // self.width):
            self.world.drive(self.id, cells)
        else:
            self._arrive(job)

    def _arrive(self, job: _Job) -> None:
        """At the site: work on a scenario task; a governor-inserted node (a survey) is done on arrival."""
        job.arrived = True
        if job.node in self.world.forest:
            self.world.execute(self.id, job.node, job.power)
        else:
            self._done.append(job.node)
            self.jobs.remove(job)

    def _handle(self, item: WorldObservation | WorldEvent) -> None:
        job = next((j for j in self.jobs if j.begun), None)
        if isinstance(item, WorldEvent):
            if item.kind == "arrived" and job is not None and not job.arrived:
                self._arrive(job)
            elif item.kind in ("task_done", "task_failed") and job is not None and item.task == job.node:
                revealed = item.kind == "task_failed" and any(
                    g.trigger_node == job.node and g.outcome == "fail" for g in self.scn.truth.groundings)
                (self._done if item.kind == "task_done" or revealed else self._failed).append(job.node)
                self.jobs.remove(job)
            elif item.kind == "blocked" and job is not None:
                job.arrived = False  # stopped in front of a blocked cell: report it, the governor repairs
                if item.cell is not None:
                    c = int(item.cell[1] * self.width + item.cell[0])
                    self.blocked.add(c)
                    self._pending_obs.append(ObstacleSeen(cells=(c,)))
            return
        if item.kind in ("site", "outcome") and item.grounding is not None:
            if item.id not in self._reported_sites:
                self._reported_sites.add(item.id)
                self._pending_obs.append(site_observation(item.grounding))
        elif item.kind in ("obstacle", "path_block", "hazard") and item.rect is not None:
            mask = rect_mask([item.rect], self.scn.grid_shape, self.scn.cell_m)
            cells = tuple(int(cy * self.width + cx) for cy, cx in zip(*mask.nonzero(), strict=True))
            if not cells:
                return
            if item.kind == "hazard":
                fault = next((f for f in self.scn.faults if f.id == item.id), None)
                until = item.tick + fault.lifetime if fault is not None and fault.lifetime is not None else None
                inside = set(cells)
                at = sorted(n for n, a in self.attrs.items() if a is not None and self._cell(a.x, a.y) in inside)
                self._pending_obs.append(HazardSeen(cells=cells, until=until, node=at[0] if at else None))
            else:
                self.blocked.update(cells)
                self._pending_obs.append(ObstacleSeen(cells=cells))

    # -- bids --------------------------------------------------------------------------------------------------

    def _cell(self, x: float, y: float) -> int:
        cx, cy = cell_of((x, y), self.scn.grid_shape, self.scn.cell_m)
        return cy * self.scn.grid_shape[1] + cx

    def _cost_grid(self) -> CostGrid:
        hard = set().union(*self.keepouts.values()) if self.keepouts else set()
        terrain_key, fields = self.terrain.planning()
        key = (len(self.blocked), hash(tuple(sorted(hard))), terrain_key)
        if self._grid is None or self._grid_key != key:
            mask = np.zeros(self.scn.grid_shape, dtype=bool)
            mask.flat[np.fromiter(self.blocked | hard, dtype=np.int64)] = True
            self._grid = self._grids.grid(*fields, mask, self.scn.cell_m, self.params.beta)
            self._grid_key = key
        return self._grid

    def _idle(self) -> bool:
        return not self.jobs and not self.lost and not self.world.is_down(self.id)

    def _bids(self, epoch: int, tick: int, frontier: tuple[str, ...], pose: tuple[float, float]) -> tuple[Proposal, ...]:
        if not self._idle() or not frontier:
            return ()
        version = self._epoch_seq.get(epoch, -1) + 1
        my_caps = set(self.spec.caps)
        scored: list[tuple[float, Proposal]] = []
        for nid in frontier:
            attrs = self.attrs.get(nid)
            if attrs is None:
                continue
            cands = self.candidates.get(nid, ())
            if cands and self.id not in cands:
                continue
            need = set(attrs.caps)
            if not need & my_caps and need:
                continue
            coalition = [self.id]
            if not need <= my_caps:
                partner = self._partner(need - my_caps, attrs, cands)
                if partner is None:
                    continue
                coalition.append(partner)
            prop = self._proposal(epoch, tick, version, nid, attrs, tuple(sorted(coalition)), pose)
            if prop is not None:
                scored.append((prop.cost, prop))
        scored.sort(key=lambda cp: (cp[0], cp[1].id))
        bids = [p for _, p in scored if p.kind is not ProposalKind.DIAGNOSE][: self.bids_per_epoch]
        scouts = [p for _, p in scored if p.kind is ProposalKind.DIAGNOSE]
        return tuple(bids + scouts[:1])

    def _scout(self, version: int, target: str, cell: int) -> Proposal | None:
        """A DIAGNOSE proposal inserting a scout node at the last known cell on the way to `target`: the robot that
        goes there senses the unknown ground ahead, so the next plan reaches further."""
        parent = self.parents.get(target)
        if parent is None or target in self.scouting.values() or target.startswith("scout."):
            return None
        sid = f"scout.{target}.{cell}"
        if sid in self.attrs:
            return None
        cm = self.scn.cell_m
        x, y = (cell % self.width + 0.5) * cm, (cell // self.width + 0.5) * cm
        spec = NodeSpec(id=sid, parent=parent, tree=target.split(".")[0], executable=True,
                        contract=Contract(summary=f"diagnostic scout towards {target}"),
                        attrs=Attributes(x=x, y=y, caps=(), work=1.0, energy=0.0))
        return Proposal(id=f"scout-{sid}", kind=ProposalKind.DIAGNOSE, source=self.id, version=version,
                        scope=(parent, sid), delta_f=ForestDelta(insert=(spec,)), cost=0.0,
                        rationale=f"sense the unknown ground between {self.id} and {target}")

    def _partner(self, missing: set[str], attrs: Attributes, cands: tuple[str, ...]) -> str | None:
        best: tuple[float, str] | None = None
        for rid, o in sorted(self.others.items()):
            if rid == self.id or o.lost or o.broken or o.busy or (cands and rid not in cands):
                continue
            if not missing <= set(self.specs[rid].caps):
                continue
            d = math.hypot(o.x - attrs.x, o.y - attrs.y)
            if best is None or d < best[0]:
                best = (d, rid)
        return None if best is None else best[1]

    def _proposal(self, epoch: int, tick: int, version: int, nid: str, attrs: Attributes,
                  coalition: tuple[str, ...], pose: tuple[float, float]) -> Proposal | None:
        grid = self._cost_grid()
        goal = self._cell(attrs.x, attrs.y)
        gcell = (goal % self.width, goal // self.width)
        claims = []
        for rid in coalition:
            spec = self.specs[rid]
            x, y = pose if rid == self.id else (self.others[rid].x, self.others[rid].y)
            start = self._cell(x, y)
            try:
                plan = grid.plan((start % self.width, start // self.width), gcell, spec.eta_e, spec.eta_t)
            except NoPath:
                return None
            ticks = to_ticks(plan.time_s, self.params.tick_s)
            path = tuple(cell_index(self.width, c) for c in plan.cells)
            unknown = next((i for i, c in enumerate(path) if not self._known(c)), None)
            if unknown is not None:
                # nobody knows whether that ground is passable: propose scouting up to it instead (own path only)
                return self._scout(version, nid, path[unknown - 1]) if rid == self.id and unknown > 1 else None
            claims.append(TravelClaim(robot=rid, path=path, energy=plan.energy, ticks=ticks,
                                      exec_energy=exec_energy(spec.eta_e, attrs.energy)))
        mine = next(c for c in claims if c.robot == self.id)
        if mine.energy + mine.exec_energy + self.spec.reserve > self.world.energy(self.id):
            return None  # a rational bidder does not offer work it cannot afford
        q = quote(tick, self.anchors.get(nid), attrs.work, [self.specs[r].power for r in coalition], claims,
                  self.params)
        return assignment(pid=f"{self.id}-e{epoch}-{nid}" + ("" if len(coalition) == 1 else "+" + "+".join(coalition)),
                          source=self.id, version=version, node=nid, coalition=coalition, claims=tuple(claims),
                          start=q.start, end=q.end, resources=attrs.resources, cost=q.cost)
