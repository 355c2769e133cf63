"""The decision cycle (Algorithm 1) as a pure function over (state, this epoch's inputs) → events.

Each epoch has two halves, so that lockstep peers can answer in between:

- `open_epoch` emits EpochStarted with the executable frontier (Eq. 3) peers may bid on.
- `close_epoch` takes the epoch's inputs — one report per robot (feedback + bids), robots found lost, inputs the
  bus already refused, proposals from other sources — and, in canonical order (robot id), records the feedback,
  derives the node transitions it implies (only for nodes the reporter owns), applies verified grounding and
  expansion, runs the constraint lifecycle, and then either repairs (a disturbance was detected: bounded repair,
  Eq. 10, then no new assignment this epoch) or assigns: every candidate proposal is recorded on the blackboard,
  verified by the gate, and the valid ones are committed in order of cost J (Eq. 8), each re-verified against the
  state the previous commits produced, so parallel commits never conflict. No valid proposal ⇒ no commitment.

Everything is applied to a `Draft` as it is emitted, so every check sees the state the previous events made, and
the events returned are exactly those whose fold gives the returned state. A commit that does not apply is never
half-applied: it is tried on a fork of the draft. Evaluation swaps parts through `Policy` (DESIGN rule 9): the gate
(full Ω, a coarse baseline gate, none), the repair policy (bounded, global, none), the forest mode (evolving,
static: no delayed-grounding refresh) and the blackboard mode (governed, flat: no ownership checks on reports and
no proposal or verification records). Wall-clock instrumentation (`Stats`) never enters an event."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import msgspec

from governor.cache import Derived
from governor.errors import GovernorError
from governor.events import (
    committed,
    BranchBlocked,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    InputRejected,
    MissionEnded,
    NodeGrounded,
    NodeTransitioned,
    Observation,
    ProposalReceived,
    RepairScoped,
    RobotLost,
    VerificationRecorded,
)
from governor.evolve import Draft
from governor.model import (
    ACTIVE,
    LIVE_CONSTRAINT,
    TERMINAL,
    TRANSITIONS,
    Anchor,
    Attributes,
    Constraint,
    Contract,
    NodeSpec,
    ConstraintScope,
    ConstraintStatus,
    NodeState,
    Trigger,
)
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind, Verdict
from governor.state import State, TaskRecord

class Gate(Protocol):
    """A verifier: one Verdict per proposal against a state; `cache` is the cycle's Derived (it may ignore it)."""

    def __call__(self, proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict: ...


class Policy(msgspec.Struct, frozen=True, kw_only=True):
    """A method's governance parts (DESIGN rule 9)."""

    name: str = "ours"
    gate: str = "full"  # full | coarse | none
    repair: str = "bounded"  # bounded | global | none
    forest: str = "evolving"  # evolving | static
    blackboard: str = "governed"  # governed | flat
    stall_epochs: int = 40  # end the mission after this many epochs without any progress
    surveys_per_epoch: int = 2  # bounded diagnostic branches inserted per epoch for ungrounded work


class Report(msgspec.Struct, frozen=True, kw_only=True):
    """What one robot sends for one epoch: its feedback and its bids."""

    epoch: int
    feedback: FeedbackRecorded
    bids: tuple[Proposal, ...] = ()


class EpochInputs(msgspec.Struct, kw_only=True):
    """Everything the governor received for the open epoch."""

    reports: Mapping[str, Report] = {}
    lost: tuple[str, ...] = ()
    rejected: tuple[InputRejected, ...] = ()
    proposals: tuple[Proposal, ...] = ()
    tick_end: int | None = None


class ProposalSource(Protocol):
    """Anything that proposes assignments for the frontier (an allocator, an agentic planner)."""

    name: str

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]: ...


class RepairSource(Protocol):
    """Proposes repairs inside a scope, and the deterministic fallback optimisation in the same scope."""

    def propose_repair(self, state: State, scope: RepairScopeLike, repair: str) -> list[Proposal]: ...

    def fallback(self, state: State, scope: RepairScopeLike, repair: str) -> list[Proposal]: ...


class RepairScopeLike(Protocol):
    disturbed: tuple[str, ...]
    units: tuple[str, ...]
    scope: tuple[str, ...]
    boundary: tuple[str, ...]


@dataclass
class Stats:
    """Instrumentation: counts and wall-clock seconds (never written to the ledger)."""

    epochs: int = 0
    candidates: int = 0
    commits: int = 0
    rejections: int = 0
    repairs: int = 0
    blocked: int = 0
    t_verify: float = 0.0
    t_ect: float = 0.0
    t_repair: float = 0.0
    t_decide: float = 0.0
    rejected_by: dict[str, int] = field(default_factory=dict)


@dataclass
class _Epoch:
    """Working set of one close_epoch call."""

    draft: Draft
    events: list[Event]
    epoch: int
    tick: int
    candidates: int = 0
    commits: int = 0
    rejections: int = 0
    refused: set[str] = field(default_factory=set)  # robots whose report was rejected (their bids go with it)
    owners: dict[str, set[str]] | None = None  # robot -> active nodes it owned when first asked (see _active_of)


class DecisionCycle:
    """Algorithm 1 with pluggable gate, sources and repair."""

    def __init__(
        self,
        policy: Policy,
        gate: Gate,
        *,
        allocators: Sequence[ProposalSource] = (),
        repairer: RepairSource | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.policy = policy
        self.gate = gate
        self.allocators = tuple(allocators)
        self.repairer = repairer
        self.clock = clock
        self.stats = Stats()
        self.derived = Derived()  # per-state values shared by this cycle's frontier, gate and belief queries
        # the owners index of the last epoch that built one, carried to the next (see _carry_owners)
        self._owners: tuple[dict[str, TaskRecord], dict[str, Node], dict[str, set[str]]] | None = None

    # -- epoch halves ----------------------------------------------------------------------------------------

    def open_epoch(self, state: State, tick: int) -> tuple[list[Event], State]:
        """EpochStarted with the frontier peers may bid on."""
        from governor.frontier import frontier

        t0 = self.clock()
        event = EpochStarted(epoch=state.epoch + 1, tick=tick, frontier=frontier(state, self.derived))
        d = Draft(state)
        d.apply(event)
        self.stats.t_decide += self.clock() - t0
        return [event], d.freeze()

    def close_epoch(self, state: State, inputs: EpochInputs) -> tuple[list[Event], State]:
        """Record the epoch's inputs, repair or assign, close the epoch (and the mission when it is over)."""
        t0 = self.clock()
        ep = _Epoch(draft=Draft(state), events=[], epoch=state.epoch, tick=state.tick)
        carried, self._owners = self._owners, None
        if carried is not None and carried[0] is state.tasks and carried[1] is state.nodes:
            ep.owners = carried[2]
        disturbed: set[str] = set()
        for rej in inputs.rejected:
            self._emit(ep, rej)
        for rid in sorted(set(inputs.lost)):
            disturbed |= self._robot_lost(ep, rid, "liveliness lost")
        for rid in sorted(inputs.reports):
            disturbed |= self._record_report(ep, rid, inputs.reports[rid])
        self._constraint_lifecycle(ep)
        disturbed |= self._path_and_energy_disturbances(ep)
        proposals = [b for rid in sorted(inputs.reports) if rid not in ep.refused for b in inputs.reports[rid].bids]
        proposals += list(inputs.proposals)
        if disturbed and self.policy.repair != "none":
            self._repair(ep, sorted(disturbed))
            # Algorithm 1 makes no new assignment in a repair epoch; the bids are still recorded as received
            # (they lapse when the next epoch opens and are made again against the repaired state)
            if self.policy.blackboard == "governed":
                for p in {q.id: q for q in proposals}.values():
                    if p.id not in ep.draft.state.proposals:
                        self._emit(ep, ProposalReceived(epoch=ep.epoch, proposal=p))
        else:
            if disturbed:
                self._local_release(ep, sorted(disturbed))
            self._assign(ep, proposals)
        tick_end = inputs.tick_end if inputs.tick_end is not None else ep.tick
        self._emit(ep, EpochEnded(epoch=ep.epoch, tick=tick_end, candidates=ep.candidates, commits=ep.commits,
                                  rejections=ep.rejections))
        self._maybe_end(ep, tick_end)
        self._carry_owners(ep)
        self.stats.epochs += 1
        self.stats.t_decide += self.clock() - t0
        return ep.events, ep.draft.freeze()

    # -- recording inputs ------------------------------------------------------------------------------------

    def _emit(self, ep: _Epoch, event: Event) -> None:
        ep.draft.apply(event)
        ep.events.append(event)

    def _try(self, ep: _Epoch, event: Event) -> GovernorError | None:
        """Apply an event on a fork of the draft; keep the fork only if it applied."""
        fork = Draft(ep.draft.freeze())
        try:
            fork.apply(event)
        except GovernorError as err:
            return err
        ep.draft = fork
        ep.events.append(event)
        return None

    def _reject(self, ep: _Epoch, source: str, channel: str, reason: str) -> None:
        self._emit(ep, InputRejected(epoch=ep.epoch, source=source, channel=channel, reason=reason))

    def _robot_lost(self, ep: _Epoch, rid: str, reason: str) -> set[str]:
        s = ep.draft.state
        robot = s.robots.get(rid)
        if robot is None or robot.status == "lost":
            return set()
        self._emit(ep, RobotLost(robot=rid, epoch=ep.epoch, reason=reason))
        return self._active_of(ep, rid)

    @staticmethod
    def _active_of(ep: _Epoch, rid: str) -> set[str]:
        """The active nodes `rid` owns now. The owners of active work are indexed once (and carried from epoch to
        epoch, see _carry_owners): while inputs are recorded work only leaves the active set (nothing is committed
        before the repair or assignment step), so the index is a superset, filtered against the current state."""
        s = ep.draft.state
        nodes, tasks, committed, running = s.nodes, s.tasks, NodeState.COMMITTED, NodeState.RUNNING
        if ep.owners is None:
            ep.owners = {}
            for t in tasks.values():
                if t.owner and ((st := nodes[t.node].state) is committed or st is running):
                    for o in t.owner:
                        ep.owners.setdefault(o, set()).add(t.node)
        mine = {n for n in ep.owners.get(rid, ())
                if (t := tasks.get(n)) is not None and rid in t.owner
                and ((st := nodes[n].state) is committed or st is running)}
        ep.owners[rid] = set(mine)  # exact now, and work only leaves the active set until the assignment step
        return mine

    def _carry_owners(self, ep: _Epoch) -> None:
        """Keep this epoch's owners index for the next one. It stays a superset of the active work each robot
        owns: a node enters the active set, and a task record gains owners, only through a commit (COMMIT is the
        one trigger into COMMITTED, START only moves COMMITTED to RUNNING, and owners are written only by a commit's
        task updates), so adding the owners of every node this epoch's commits touched covers all new ownership.
        It is used only if the next epoch starts from exactly the task and forest dicts this epoch ended with."""
        owners = ep.owners
        if owners is None:
            return
        final = ep.draft.state
        tasks = final.tasks
        for ev in ep.events:
            if type(ev) is Committed:
                touched = {u.node for u in ev.delta_b.tasks}
                touched.update([c.node for c in ev.delta_f.changes])
                for n in touched:
                    t = tasks.get(n)
                    if t is not None:
                        for o in t.owner:
                            owners.setdefault(o, set()).add(n)
        self._owners = (tasks, final.nodes, owners)

    def _record_report(self, ep: _Epoch, rid: str, rep: Report) -> set[str]:
        why = self._refuse(ep, rid, rep)
        if why is not None:
            ep.refused.add(rid)
            self._reject(ep, rid, "feedback", why)
            return set()
        fb = rep.feedback
        disturbed: set[str] = set()
        for nodes, trigger in ((fb.started, Trigger.START), (fb.completed, Trigger.COMPLETE), (fb.failed, Trigger.FAIL)):
            for nid in sorted(set(nodes)):
                if not self._owned(ep.draft.state, nid, rid):
                    self._reject(ep, rid, "feedback", f"not owner: {trigger.value} of {nid!r}")
                    continue
                node = ep.draft.state.nodes[nid]
                if trigger is Trigger.START and node.state is not NodeState.COMMITTED:
                    continue
                if (node.state, trigger) not in TRANSITIONS:
                    self._reject(ep, rid, "feedback", f"illegal: {trigger.value} of {nid!r} in {node.state.value}")
                    continue
                self._emit(ep, NodeTransitioned(node=nid, trigger=trigger, tick=fb.tick, robot=rid))
                if trigger is Trigger.FAIL:
                    disturbed.add(nid)
        if fb.status == "broken":
            disturbed |= self._active_of(ep, rid)
        for ob in fb.observations:
            if ob.kind == "site":
                self._ground(ep, rid, ob, fb.tick)
            elif ob.kind == "hazard":
                self._admit_hazard(ep, rid, ob.cells, ob.until, ob.node)
        return disturbed

    def _refuse(self, ep: _Epoch, rid: str, rep: Report) -> str | None:
        """Why a report (feedback and bids) is refused as a whole, or None; a refused report applies nothing."""
        s = ep.draft.state
        fb = rep.feedback
        if fb.robot != rid:
            return f"spoofed: report names robot {fb.robot!r}"
        if rid not in s.robots:
            return "unknown robot"
        if s.robots[rid].status == "lost":
            return "robot was declared lost"
        if rep.epoch != ep.epoch or fb.epoch != ep.epoch:
            return f"stale: report for epoch {fb.epoch}, open epoch is {ep.epoch}"
        if not all(math.isfinite(v) for v in (fb.x, fb.y, fb.energy, fb.progress)) or fb.energy < 0:
            return "malformed: non-finite or negative pose/energy/progress"
        for ob in fb.observations:
            if ob.kind == "terrain" and len(ob.values) != 4 * len(ob.cells):
                return "malformed: terrain observation needs four values per cell"
        self._emit(ep, fb)  # nothing else in recording feedback can fail, so no fork is needed
        return None

    def _owned(self, s: State, nid: str, rid: str) -> bool:
        if nid not in s.nodes:
            return False
        if self.policy.blackboard == "flat":
            return True
        task = s.tasks.get(nid)
        return task is not None and rid in task.owner

    def _ground(self, ep: _Epoch, rid: str, ob: Observation, tick: int) -> None:
        """Verified delayed grounding: an ungrounded, open node learns its attributes (and descendants)."""
        if self.policy.forest == "static":
            return
        s = ep.draft.state
        nid = ob.node
        if nid is None:
            return
        if nid not in s.nodes:
            if ob.attrs is None and ob.expansion and not any(c.id in s.nodes for c in ob.expansion):
                self._apply_grounding(ep, rid, NodeGrounded(node=nid, expansion=ob.expansion, add_preds=ob.add_preds,
                                                            source=rid, tick=tick))
            return
        if s.nodes[nid].attrs is not None or not s.nodes[nid].executable:
            return
        attrs = ob.attrs
        if attrs is None:
            if ob.expansion:
                self._apply_grounding(ep, rid, NodeGrounded(node=nid, expansion=ob.expansion, add_preds=ob.add_preds,
                                                            source=rid, tick=tick))
            return
        if not all(math.isfinite(v) for v in (attrs.x, attrs.y, attrs.work, attrs.energy)) or attrs.work < 0:
            self._reject(ep, rid, "feedback", f"malformed: grounding of {nid!r} has non-finite attributes")
            return
        self._apply_grounding(ep, rid, NodeGrounded(node=nid, attrs=attrs, expansion=ob.expansion,
                                                    add_preds=ob.add_preds, source=rid, tick=tick))

    def _apply_grounding(self, ep: _Epoch, rid: str, event: NodeGrounded) -> None:
        err = self._try(ep, event)
        if err is not None:
            self._reject(ep, rid, "feedback", f"malformed: grounding of {event.node!r}: {err}")

    def _admit_hazard(self, ep: _Epoch, rid: str, cells: tuple[int, ...], until: int | None, node: str | None) -> None:
        """A hazard becomes a candidate keepout; its check (the reporter's sensor covers the cells) verifies it hard,
        and a hazard over a node's site also holds that node (protective) until it expires."""
        s = ep.draft.state
        if not cells:
            return
        base = f"hz-{ep.epoch}-{rid}-{min(cells)}"
        if base in s.constraints:
            return
        scope = ConstraintScope(cells=tuple(sorted(set(cells))))
        cand = Constraint(id=base, type="keepout", scope=scope, guard="while-unresolved", check="sensor-covers",
                          source=rid, status=ConstraintStatus.CANDIDATE, evidence=(f"{rid}@{s.tick}",), until=until,
                          safety_critical=True)
        if self._try(ep, ConstraintAdmitted(constraint=cand)) is not None:
            return
        ok = self._sensor_covers(ep.draft.state, rid, cells)
        status = ConstraintStatus.VERIFIED_HARD if ok else ConstraintStatus.REJECTED
        self._emit(ep, ConstraintChanged(id=base, status=status, reason="sensor-covers" if ok else "outside sensor range"))
        if ok and node is not None and node in s.nodes:
            hold = Constraint(id=base + "-hold", type="keepout", scope=ConstraintScope(nodes=(node,), cells=scope.cells),
                              guard="while-unresolved", check="hazard-at-site", source=rid,
                              status=ConstraintStatus.PROTECTIVE, evidence=(base,), until=until, safety_critical=True)
            self._try(ep, ConstraintAdmitted(constraint=hold))

    @staticmethod
    def _sensor_covers(s: State, rid: str, cells: tuple[int, ...]) -> bool:
        world, robot = s.world, s.robots.get(rid)
        if world is None or robot is None:
            return False
        w, cm = world.mu_e.width, world.mu_e.cell_m
        reach = robot.sensor_radius + cm * 1.5
        for c in cells:
            if not 0 <= c < w * world.mu_e.height:
                return False
            cx, cy = (c % w + 0.5) * cm, (c // w + 0.5) * cm
            if math.hypot(cx - robot.x, cy - robot.y) > reach:
                return False
        return True

    def _constraint_lifecycle(self, ep: _Epoch) -> None:
        s = ep.draft.state
        over, rejected, tick = ConstraintStatus.EXPIRED, ConstraintStatus.REJECTED, s.tick
        due = sorted(cid for cid, c in s.constraints.items()
                     if c.until is not None and c.until <= tick and c.status is not over and c.status is not rejected)
        for cid in due:
            c = s.constraints[cid]
            if c.status in LIVE_CONSTRAINT or c.status is ConstraintStatus.CANDIDATE:
                self._emit(ep, ConstraintChanged(id=cid, status=ConstraintStatus.EXPIRED, reason="lifetime over"))
        s = ep.draft.state
        opening = sorted(cid for cid, c in s.constraints.items()
                         if c.status is ConstraintStatus.CANDIDATE and c.guard == "window" and c.since is not None
                         and c.since <= tick and (c.until is None or tick < c.until))
        for cid in opening:
            self._open_window(ep, s.constraints[cid])

    def _open_window(self, ep: _Epoch, c: Constraint) -> None:
        """A declared site-operations window opens: its check (the keepout is on the declared schedule, over map
        cells) verifies it hard, and it holds (protective) every unfinished node whose site lies inside it."""
        s = ep.draft.state
        cells = c.scope.cells
        world = s.world
        ok = (c.check == "site-notice" and c.source == "site-ops" and bool(cells) and world is not None
              and all(0 <= x < world.mu_e.width * world.mu_e.height for x in cells))
        status = ConstraintStatus.VERIFIED_HARD if ok else ConstraintStatus.REJECTED
        self._emit(ep, ConstraintChanged(id=c.id, status=status,
                                         reason="site-notice: window open" if ok else "site-notice: not a map keepout"))
        if not ok or world is None:
            return
        from governor.beliefs import cell_of

        inside = set(cells)

        def site_inside(a: Attributes) -> bool:
            try:
                return cell_of(world, a.x, a.y, self.derived) in inside
            except ValueError:  # a site off the map is no site under the window
                return False

        held = sorted(nid for nid, n in s.nodes.items()
                      if n.executable and n.attrs is not None and n.state not in TERMINAL and site_inside(n.attrs))
        if held:
            hold = Constraint(id=c.id + "-hold", type="keepout", scope=ConstraintScope(nodes=tuple(held), cells=cells),
                              guard="window", check="hazard-at-site", source=c.source,
                              status=ConstraintStatus.PROTECTIVE, evidence=(c.id,), until=c.until, since=c.since,
                              safety_critical=True)
            self._try(ep, ConstraintAdmitted(constraint=hold))

    def _path_and_energy_disturbances(self, ep: _Epoch) -> set[str]:
        """Committed work whose claimed path crosses a newly blocked cell or a hard keepout, or whose robot's
        reported energy no longer covers its pending trace plus reserve."""
        from governor.beliefs import forbidden_cells

        s = ep.draft.state
        bad = forbidden_cells(s, self.derived)
        blocked = s.blocked
        out: set[str] = set()
        for rid in sorted(s.robots):
            r = s.robots[rid]
            if r.status == "lost" or not r.trace:
                continue
            pending = [e for e in r.trace if s.nodes[e.node].state is NodeState.COMMITTED]
            for e in r.trace:
                if s.nodes[e.node].state in ACTIVE and (
                    not bad.isdisjoint(e.path) or not blocked.keys().isdisjoint(e.path)
                ):
                    out.add(e.node)
            if pending and sum(e.energy for e in pending) + r.reserve > r.energy + 1e-9:
                out |= {e.node for e in pending}
        return out

    # -- assignment ------------------------------------------------------------------------------------------

    def _verify(self, ep: _Epoch, p: Proposal) -> Verdict:
        t0 = self.clock()
        verdict = self.gate(p, ep.draft.state, cache=self.derived)
        self.stats.t_verify += self.clock() - t0
        self.stats.candidates += 1
        ep.candidates += 1
        if not verdict.ok:
            ep.rejections += 1
            self.stats.rejections += 1
            for pred in verdict.failed():
                self.stats.rejected_by[pred] = self.stats.rejected_by.get(pred, 0) + 1
        return verdict

    def _record_verdict(self, ep: _Epoch, p: Proposal, verdict: Verdict) -> None:
        if self.policy.blackboard == "governed":
            self._emit(ep, VerificationRecorded(epoch=ep.epoch, verdict=verdict, nodes=_nodes_of(p), source=p.source))

    def _commit(self, ep: _Epoch, p: Proposal) -> bool:
        event = committed(p, epoch=ep.epoch, tick=ep.draft.state.tick)
        if self._try(ep, event) is not None:
            return False
        ep.commits += 1
        self.stats.commits += 1
        return True

    def _select_and_commit(self, ep: _Epoch, proposals: Sequence[Proposal]) -> list[Proposal]:
        """Verify every candidate, then commit valid ones by (J, id), re-verifying after each commit (Eq. 8)."""
        unique: dict[str, Proposal] = {}
        for p in proposals:
            unique.setdefault(p.id, p)
        if self.policy.blackboard == "governed":
            for p in unique.values():
                self._emit(ep, ProposalReceived(epoch=ep.epoch, proposal=p))
        valid: list[Proposal] = []
        for p in unique.values():
            verdict = self._verify(ep, p)
            self._record_verdict(ep, p, verdict)
            if verdict.ok:
                valid.append(p)
        valid.sort(key=lambda p: (_finite(p.cost), p.id))
        committed: list[Proposal] = []
        settled: set[str] = set()
        dirty = False
        for p in valid:
            if p.kind is ProposalKind.REPAIR and settled & set(_nodes_of(p)):
                continue  # another repair of the same node won this round (Eq. 8: one p* per node)
            if dirty:
                verdict = self._verify(ep, p)
                if not verdict.ok:
                    self._record_verdict(ep, p, verdict)
                    continue
            if self._commit(ep, p):
                committed.append(p)
                if p.kind is ProposalKind.REPAIR:
                    settled.update(c.node for c in p.delta_f.changes)
                dirty = True
        return committed

    def _assign(self, ep: _Epoch, bids: list[Proposal]) -> None:
        from governor.frontier import frontier

        front = frontier(ep.draft.state, self.derived)
        proposals = list(bids)
        if front:
            for src in self.allocators:
                proposals += src.propose(ep.draft.state, front)
        if self.policy.forest == "evolving":
            proposals += _survey_proposals(ep.draft.state, self.policy.surveys_per_epoch)
        if proposals:
            self._select_and_commit(ep, proposals)

    # -- repair ----------------------------------------------------------------------------------------------

    def _repair(self, ep: _Epoch, disturbed: list[str]) -> None:
        """Bounded repair (Eq. 10): scope by hard closure, repair proposals in scope, else fallback in the same
        scope, else defer (release to the frontier), else block the branch."""
        from governor.ect import derive_ect
        from governor.scope import affected_scope

        t0 = self.clock()
        s = ep.draft.state
        t1 = self.clock()
        ect = derive_ect(s)
        self.stats.t_ect += self.clock() - t1
        if self.policy.repair == "global":
            scope = _global_scope(s, disturbed)
        else:
            scope = affected_scope(s, ect, disturbed)
        rid = f"R{ep.epoch}"
        self._emit(ep, RepairScoped(repair=rid, epoch=ep.epoch, disturbed=tuple(disturbed), units=scope.units,
                                    scope=scope.scope, boundary=scope.boundary, reason="disturbance"))
        self.stats.repairs += 1
        pending = set(disturbed)
        if self.repairer is not None:
            for stage in (self.repairer.propose_repair, self.repairer.fallback):
                if not pending:
                    break
                done = self._select_and_commit(ep, stage(ep.draft.state, scope, rid))
                for p in done:
                    pending -= set(_nodes_of(p))
        needs = sorted(n for n in pending if ep.draft.state.nodes[n].state in (NodeState.COMMITTED, NodeState.RUNNING, NodeState.FAILED))
        if needs:
            defer = _defer_proposal(ep.draft.state, needs, rid, ep.epoch)
            if self._select_and_commit(ep, [defer]):
                pending -= set(needs)
        blockable = sorted(n for n in pending if ep.draft.state.nodes[n].state in (NodeState.OPEN, NodeState.READY, NodeState.FAILED))
        if blockable:
            if self._try(ep, BranchBlocked(repair=rid, nodes=tuple(blockable), reason="no verified repair", tick=ep.tick)) is None:
                self.stats.blocked += 1
        self.stats.t_repair += self.clock() - t0

    def _local_release(self, ep: _Epoch, disturbed: list[str]) -> None:
        """Without structural repair: a lost robot's commitments go back to the frontier; failed work stays failed."""
        s = ep.draft.state
        for nid in disturbed:
            if s.nodes[nid].state in ACTIVE:
                self._try(ep, NodeTransitioned(node=nid, trigger=Trigger.RELEASE, tick=ep.tick, reason="owner lost"))

    # -- end of mission --------------------------------------------------------------------------------------

    def _maybe_end(self, ep: _Epoch, tick: int) -> None:
        s = ep.draft.state
        completed, abandoned = NodeState.COMPLETED, NodeState.ABANDONED
        committed, running = NodeState.COMMITTED, NodeState.RUNNING
        finished, active = True, False
        for n in s.nodes.values():
            st = n.state
            if st is completed or st is abandoned or not n.executable:
                continue
            if st is NodeState.READY and is_diagnostic(n.id):
                continue  # an untaken survey or scout is not mission work
            finished = False
            if st is committed or st is running:
                active = True
                break
        if finished:
            self._emit(ep, MissionEnded(epoch=ep.epoch, tick=tick, reason="all executable nodes completed"))
            return
        idle = ep.epoch - s.progress_epoch
        if not active and idle >= self.policy.stall_epochs:
            self._emit(ep, MissionEnded(epoch=ep.epoch, tick=tick, reason=f"stalled: no progress for {idle} epochs"))
        elif s.mission is not None and ep.epoch >= s.mission.params.max_epochs:
            self._emit(ep, MissionEnded(epoch=ep.epoch, tick=tick, reason="epoch limit reached"))


DIAGNOSTIC_PREFIXES = ("diag.", "scout.")


def is_diagnostic(node: str) -> bool:
    """Nodes inserted by DIAGNOSE proposals (surveys of ungrounded sites, scouts of unknown ground)."""
    return node.startswith(DIAGNOSTIC_PREFIXES)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.inf


def _nodes_of(p: Proposal) -> tuple[str, ...]:
    nodes = set(p.scope) | {c.node for c in p.delta_f.changes} | {t.node for t in p.delta_b.tasks}
    return tuple(sorted(nodes))


SURVEY_RING_M = 4.0  # spacing of the search pattern around a site hint
SURVEY_ATTEMPTS = 25
SURVEY_STALE_EPOCHS = 10  # a survey nobody could take for this long is abandoned for the next search point


def survey_point(hint: tuple[float, float], k: int) -> tuple[float, float]:
    """The k-th point of the search pattern: the hint itself, then rings of 8 points every SURVEY_RING_M metres."""
    if k == 0:
        return hint
    ring, slot = (k - 1) // 8 + 1, (k - 1) % 8
    angle = slot * math.pi / 4 + (ring % 2) * math.pi / 8
    return (hint[0] + ring * SURVEY_RING_M * math.cos(angle), hint[1] + ring * SURVEY_RING_M * math.sin(angle))


def _survey_proposals(s: State, limit: int) -> list[Proposal]:
    """Bounded diagnostic branches (kind DIAGNOSE): an ungrounded executable node whose predecessors are all done
    cannot become ready until something observes its site, so insert one survey node near its expected site; the
    robot that drives there senses the site and the observation grounds the node. A survey that ends without
    grounding it is followed by the next point of a deterministic search pattern (at most SURVEY_ATTEMPTS)."""
    from governor.evolve import Draft

    if limit <= 0:
        return []
    view = Draft(s)
    world = s.world
    out: list[Proposal] = []
    open_ = NodeState.OPEN
    waiting = sorted(n for n, v in s.nodes.items() if v.attrs is None and v.state is open_ and v.executable)
    for nid in waiting:
        node = s.nodes[nid]
        hint = node.contract.site_hint
        if hint is None or node.parent is None or not view.preds_done(node):
            continue
        prefix = f"diag.{nid}."
        tried = sorted((c for c in s.nodes[node.parent].children if c.startswith(prefix)),
                       key=lambda c: int(c[len(prefix):]))
        last = s.nodes[tried[-1]] if tried else None
        changes: tuple[NodeChange, ...] = ()
        if last is not None and last.state is not NodeState.COMPLETED:
            anchor = last.contract.anchor
            stale = last.state is NodeState.READY and anchor is not None and s.mission is not None and (
                s.tick - anchor.earliest >= SURVEY_STALE_EPOCHS * s.mission.params.epoch_ticks)
            if not stale:
                continue
            changes = (NodeChange(node=last.id, trigger=Trigger.ABANDON),)  # nobody could reach it: move on
        k = int(tried[-1][len(prefix):]) + 1 if tried else 0
        point = None
        while k < SURVEY_ATTEMPTS and point is None:
            x, y = survey_point(hint, k)
            if world is not None:
                x = min(max(x, 0.0), world.mu_e.width * world.mu_e.cell_m - 1e-6)
                y = min(max(y, 0.0), world.mu_e.height * world.mu_e.cell_m - 1e-6)
                cell = int(y // world.mu_e.cell_m) * world.mu_e.width + int(x // world.mu_e.cell_m)
                if cell in s.blocked:
                    k += 1
                    continue
            point = (x, y)
        if point is None:
            continue
        diag = f"{prefix}{k}"
        spec = NodeSpec(id=diag, parent=node.parent, tree=node.tree, executable=True,
                        contract=Contract(summary=f"diagnostic survey of {nid}", anchor=Anchor(earliest=s.tick)),
                        attrs=Attributes(x=point[0], y=point[1], caps=(), work=1.0, energy=0.0))
        scope = {diag, nid, node.parent} | {c.node for c in changes}
        out.append(Proposal(id=f"survey-{diag}", kind=ProposalKind.DIAGNOSE, source="governor", version=s.version,
                            scope=tuple(sorted(scope)), delta_f=ForestDelta(changes=changes, insert=(spec,)),
                            cost=0.0, rationale=f"observe the site of ungrounded {nid}"))
        if len(out) >= limit:
            break
    return out


def _defer_proposal(s: State, nodes: list[str], repair: str, epoch: int) -> Proposal:
    """Release active or failed work back to the frontier (kind DEFER): the smallest verified repair."""
    changes = []
    for n in nodes:
        trig = Trigger.RETRY if s.nodes[n].state is NodeState.FAILED else Trigger.RELEASE
        changes.append(NodeChange(node=n, trigger=trig))
    return Proposal(
        id=f"{repair}-defer",
        kind=ProposalKind.DEFER,
        source="governor",
        version=s.version,
        scope=tuple(nodes),
        delta_f=ForestDelta(changes=tuple(changes)),
        cost=0.0,
        repair=repair,
        rationale="release disturbed work to the frontier",
    )


class _Scope(msgspec.Struct, frozen=True, kw_only=True):
    disturbed: tuple[str, ...]
    units: tuple[str, ...]
    scope: tuple[str, ...]
    boundary: tuple[str, ...] = ()


def _global_scope(s: State, disturbed: list[str]) -> _Scope:
    """Global repair: every node that is not completed or frozen is in scope."""
    nodes = tuple(sorted(n for n, v in s.nodes.items() if v.state not in (NodeState.COMPLETED, NodeState.FROZEN)))
    return _Scope(disturbed=tuple(disturbed), units=nodes, scope=nodes)

