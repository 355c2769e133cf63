"""The decision cycle (Algorithm 1) as a pure function over (state, this epoch's inputs) → events.

Each epoch has two halves, so that lockstep peers can answer in between:

- `open_epoch` emits EpochStarted with the executable frontier (Eq. 4) peers may bid on.
- `close_epoch` runs the named steps of one decision, each in its own module:
  1. intake — record the rejections the bus already made, what the declared sources' models said (source
     order), the robots found lost, then each robot's report in canonical order (robot id): feedback, the node transitions it implies, grounding, hazards (`intake`);
  2. constraint lifecycle — expire, open declared windows (`constraints`);
  3. disturbances — failed work, work of broken or lost robots, paths crossing new obstacles or keepouts, energy
     that no longer covers the trace (`intake`, `repair`);
  4. decide — a disturbance with structural repair: repair (Eq. 12) and no new assignment this epoch, the bids
     only recorded as received; otherwise release lost work locally and assign: every candidate verified by the
     gate, the valid ones committed by (J, id) with re-verification (Eqs. 10–11, `selection`);
  5. close — EpochEnded, and MissionEnded when all executable work is done, progress has stalled or the epoch
     limit is reached; the owner index is carried to the next epoch (`owners`).

Everything is applied to the epoch's working `Draft` as it is emitted (`epoch`), so the events returned are exactly
those whose fold gives the returned state. Evaluation swaps parts through `Policy` (docs/design.md rule 9, `policy`); the
gate and the proposal and repair sources are handed in by the composition root (`sources`). Wall-clock
instrumentation (`Stats`) never enters an event; the time the sources spend generating proposals is counted as
`t_propose`, apart from the decision time `t_decide`."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from governor.derive.cache import Derived
from governor.cycle import constraints, intake
from governor.cycle.epoch import Epoch, EpochInputs, Stats
from governor.cycle.owners import OwnerIndex
from governor.cycle.policy import ForestMode, Policy, RepairMode
from governor.cycle.repair import Repair, local_release, path_and_energy_disturbances
from governor.cycle.selection import Selection
from governor.cycle.sources import Gate, ProposalSource, RepairSource
from governor.events import EpochEnded, EpochStarted, Event, MissionEnded
from governor.fold.draft import Draft
from governor.fold.evolve import apply
from governor.model import BlackboardMode, NodeState
from governor.proposals import Proposal
from governor.state.state import State
from governor.cycle.surveys import SurveySource
from governor.model import is_diagnostic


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
        self._opened = 0.0  # the decision time of the open half of the current epoch
        self.surveys = SurveySource(policy.surveys_per_epoch) if policy.forest is ForestMode.EVOLVING else None
        self.owners = OwnerIndex()
        self.derived = Derived()  # per-state values shared by this cycle's frontier, gate and belief queries
        self.selection = Selection(gate, policy.blackboard is BlackboardMode.GOVERNED, clock, self.stats,
                                   self.derived)
        self.repair = Repair(policy.repair, repairer, self.selection, clock, self.stats)

    def open_epoch(self, state: State, tick: int) -> tuple[list[Event], State]:
        """EpochStarted with the frontier peers may bid on (as the blackboard shows it, `Selection.frontier`)."""
        t0 = self.clock()
        event = EpochStarted(epoch=state.clock.epoch + 1, tick=tick, frontier=self.selection.frontier(state))
        d = Draft(state)
        apply(d, event)
        self._opened = self.clock() - t0
        self.stats.t_decide += self._opened
        return [event], d.freeze()

    def close_epoch(self, state: State, inputs: EpochInputs) -> tuple[list[Event], State]:
        """Record the epoch's inputs, repair or assign, close the epoch (and the mission when it is over)."""
        t0, p0 = self.clock(), self.stats.t_propose
        ep = Epoch.of(state, self.derived)
        self.owners.begin(state)
        disturbed = self._intake(ep, inputs)
        constraints.run_lifecycle(ep)
        disturbed |= path_and_energy_disturbances(ep)
        proposals = self._candidates(ep, inputs)
        if disturbed and self.policy.repair is not RepairMode.NONE:
            self.repair.repair(ep, sorted(disturbed))
            # Algorithm 1 makes no new assignment in a repair epoch; the bids are still recorded as received
            # (they lapse when the next epoch opens and are made again against the repaired state)
            self.selection.record_received(ep, proposals)
        else:
            if disturbed:
                local_release(ep, sorted(disturbed))
            self.selection.assign(ep, proposals, self.allocators, self.surveys)
        self._close(ep, inputs.tick_end if inputs.tick_end is not None else ep.tick)
        self.owners.carry(ep.state, ep.events)
        self.stats.epochs += 1
        took = self.clock() - t0 - (self.stats.t_propose - p0)  # sources' time is proposal time
        self.stats.t_decide += took
        self.stats.epoch_decide.append(took + self._opened)
        self._opened = 0.0
        return ep.events, ep.draft.freeze()

    def _intake(self, ep: Epoch, inputs: EpochInputs) -> set[str]:
        """Record rejections, lost robots and reports; the nodes they disturb."""
        disturbed: set[str] = set()
        for rej in inputs.rejected:
            ep.emit(rej)
        for said in sorted(inputs.answered, key=lambda a: a.source):
            ep.emit(said)
        for rid in sorted(set(inputs.lost)):
            disturbed |= intake.record_lost(ep, self.owners, rid, "liveliness lost")
        for rid in sorted(inputs.reports):
            disturbed |= intake.record_report(ep, self.policy, self.owners, rid, inputs.reports[rid])
        return disturbed

    def _candidates(self, ep: Epoch, inputs: EpochInputs) -> list[Proposal]:
        """The bids of accepted reports (robot order) when the policy takes bids, then the other sources'
        proposals."""
        reports = inputs.reports if self.policy.robot_bids else {}
        proposals = [b for rid in sorted(reports) if rid not in ep.refused for b in reports[rid].bids]
        proposals += list(inputs.proposals)
        return proposals

    def _close(self, ep: Epoch, tick: int) -> None:
        """EpochEnded, then MissionEnded if the mission is over."""
        ep.emit(EpochEnded(epoch=ep.epoch, tick=tick, candidates=ep.candidates, commits=ep.commits,
                           rejections=ep.rejections))
        reason = self._end_reason(ep.state, ep.epoch)
        if reason is not None:
            ep.emit(MissionEnded(epoch=ep.epoch, tick=tick, reason=reason))

    def _end_reason(self, s: State, epoch: int) -> str | None:
        """Why the mission ends now: all executable work done, stalled, or the epoch limit; None if it goes on."""
        completed, abandoned = NodeState.COMPLETED, NodeState.ABANDONED
        committed, running = NodeState.COMMITTED, NodeState.RUNNING
        finished, active = True, False
        for n in s.forest.nodes.values():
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
            return "all executable nodes completed"
        idle = epoch - s.books.progress_epoch
        if not active and idle >= self.policy.stall_epochs:
            return f"stalled: no progress for {idle} epochs"
        if epoch >= s.mission.params.max_epochs:
            return "epoch limit reached"
        return None
