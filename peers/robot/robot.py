"""A robot peer's logic, sans-I/O: it learns the mission from the ledger, simulates only its own body in the true
static map (a one-robot sim2d World regenerated from the declared scenario and seed), executes its committed
trace, senses, and answers each epoch with one report: feedback (pose, energy, status, progress, started /
completed / failed nodes, observations) and bids.

Its view of the mission comes only from ledger events (peers/robot/knowledge.py); its bids are planned on its
belief map and priced by the one pricing rule (peers/robot/bidding.py). It measures the terrain it senses and
reports each cell once (peers/robot/terrain_belief.py). What is left here is the robot's own committed work: the
jobs the commits give it, driving and working its body through them, and turning what the body perceives into the
observations it reports.

Answers are kept per epoch, so a repeated epoch event (a restarted governor asking again) gets the same answer
and never a second physics step. It draws no random numbers.

`t_bids` sums the CPU time of this robot's thread spent planning bids (physics and feedback excluded): the
robot's share of a mission's proposal time. CPU time, not wall-clock, because in-process robots are threads of
one interpreter and each one's wall-clock would also count the turns the others took."""

from __future__ import annotations

import time
from dataclasses import dataclass

import msgspec

from governor.events import (BranchBlocked, ClearSeen, Committed, EpochStarted, Event, FeedbackRecorded, Forked,
                             HazardSeen, MissionDeclared, MissionEnded, NodeTransitioned, Observation, ObstacleSeen,
                             RobotLost)
from governor.messages import Report
from governor.model import RobotStatus, Trigger
from governor.proposals import Proposal, TraceEntry
from peers.convert import site_observation
from peers.robot.bidding import Bidder
from peers.robot.knowledge import Knowledge
from peers.robot.terrain_belief import TerrainBelief
from sim2d import Scenario
from sim2d.faults import revised
from sim2d.planner import GridCache
from sim2d.scenario import rect_mask
from sim2d.world.records import Event as WorldEvent
from sim2d.world.records import Observation as WorldObservation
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


class RobotPeer:
    """The logic of one robot peer (feed it ledger events; ask it for epoch answers)."""

    def __init__(self, robot_id: str, decl: MissionDeclared, scn: Scenario, *, bids_per_epoch: int = 3,
                 grids: GridCache | None = None) -> None:
        self.id = robot_id
        self.scn = scn
        self.spec = next(r for r in decl.robots if r.id == robot_id)
        self.specs = {r.id: r for r in decl.robots}
        self.world = World(scn, [robot_id])
        self.width = scn.grid_shape[1]
        self.know = Knowledge(decl, scn)
        self.jobs: list[_Job] = []
        self.answers: dict[int, Report] = {}
        self.ended = self.lost = False
        self.t_bids = 0.0  # seconds of bid planning (never on the ledger): proposal time, not decision time
        self._reported_sites: set[str] = set()
        self.terrain = TerrainBelief(robot_id, decl, scn)  # what it measured and reports; the belief it bids on
        self.bidder = Bidder(robot_id, decl, self.know, self.terrain, grids if grids is not None else GridCache(size=1),
                             bids_per_epoch)
        self._epoch_seq: dict[int, int] = {}
        self._pending_obs: list[Observation] = []
        self._sense_key: tuple[int, int] | None = None  # (cell, blocking version) of the last sensing
        self._done: list[str] = []
        self._failed: list[str] = []
        self._started: list[str] = []

    # -- the ledger ------------------------------------------------------------------------------------------

    def on_event(self, event: Event, seq: int) -> None:
        """Update this robot's view and its jobs from one ledger event (at ledger position `seq`)."""
        match event:
            case EpochStarted():
                self._epoch_seq[event.epoch] = seq
            case Committed():
                self._on_commit(event)
            case NodeTransitioned():
                if event.trigger in _ENDS:
                    self._drop(event.node)
            case FeedbackRecorded():
                self.terrain.on_feedback(event)
            case RobotLost():
                if event.robot == self.id:
                    self.lost = True
            case BranchBlocked():
                for n in event.nodes:
                    self._drop(n)
            case MissionEnded():
                self.ended = True
            case Forked():  # a fork's site faults from its first tick on (the world has not reached them yet)
                self.scn = msgspec.structs.replace(self.scn, faults=revised(
                    self.scn.faults, event.removed, [msgspec.structs.asdict(a) for a in event.added]))
                self.world.truth.reschedule(self.scn.faults)
        self.know.learn(event)

    def _on_commit(self, c: Committed) -> None:
        others = self.know.others
        self.know.insert(c.delta_f.insert)
        for ch in c.delta_f.changes:
            if ch.trigger in (Trigger.RELEASE, Trigger.RETRY, Trigger.BLOCK, Trigger.ABANDON):
                self._drop(ch.node)
        for rem in c.delta_b.trace_remove:
            if rem.robot == self.id:
                self._drop_mine(rem.node)
            elif rem.robot in others:
                others[rem.robot].busy.discard(rem.node)
        power = sum(self.specs[r].power for r in c.coalition if r in self.specs)
        for add in c.delta_b.trace_add:
            if add.robot == self.id:
                self._add_job(add.entry, power)
            elif add.robot in others:
                others[add.robot].busy.add(add.entry.node)

    def _add_job(self, entry: TraceEntry, power: float) -> None:
        self.jobs.append(_Job(node=entry.node, start=entry.start, path=entry.path, power=power or self.spec.power))
        self.jobs.sort(key=lambda j: (j.start, j.node))

    def _drop(self, node: str) -> None:
        self.know.drop(node)
        self._drop_mine(node)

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
        know = self.know
        x, y = self.world.pose(self.id)
        terrain = self.terrain.take()
        current = next((j for j in self.jobs if j.begun), None)
        fb = FeedbackRecorded(
            epoch=epoch, robot=self.id, tick=tick, x=round(x, 6), y=round(y, 6),
            energy=round(self.world.energy(self.id), 6), status=status, node=current.node if current else None,
            progress=0.0, started=tuple(sorted(set(self._started))), completed=tuple(sorted(set(self._done))),
            failed=tuple(sorted(set(self._failed))),
            observations=tuple(self._pending_obs)
            + ((ClearSeen(cells=tuple(sorted(know.pending_clear))),) if know.pending_clear else ())
            + ((terrain,) if terrain is not None else ()),
        )
        know.sensed |= know.pending_clear
        self._started, self._done, self._failed, self._pending_obs = [], [], [], []
        know.pending_clear = set()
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
        know = self.know
        if know.surveyed is None:
            return
        new -= know.surveyed
        new -= know.sensed
        know.pending_clear |= new

    def _start_next(self) -> None:
        if not self.jobs or self.world.is_down(self.id) or any(j.begun for j in self.jobs):
            return
        job = self.jobs[0]
        if job.start > self.world.tick:
            return
        job.begun = True
        self._started.append(job.node)
        cells = [(c % self.width, c // self.width) for c in job.path]
        here = self.know.cell(*self.world.pose(self.id))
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
                    self.know.blocked.add(c)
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
                at = sorted(n for n, a in self.know.attrs.items() if a is not None and self.know.cell(a.x, a.y) in inside)
                self._pending_obs.append(HazardSeen(cells=cells, until=until, node=at[0] if at else None))
            else:
                self.know.blocked.update(cells)
                self._pending_obs.append(ObstacleSeen(cells=cells))

    # -- bids --------------------------------------------------------------------------------------------------

    def _bids(self, epoch: int, tick: int, frontier: tuple[str, ...], pose: tuple[float, float]) -> tuple[Proposal, ...]:
        idle = not self.jobs and not self.lost and not self.world.is_down(self.id)
        if not idle or not frontier:
            return ()
        version = self._epoch_seq.get(epoch, -1) + 1
        return self.bidder.bids(epoch, version, tick, frontier, pose, self.world.energy(self.id))
