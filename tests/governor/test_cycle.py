"""The decision cycle (Algorithm 1) as stories: small missions built by hand, epochs driven through
`DecisionCycle.open_epoch/close_epoch` with hand-built reports, facts asserted on the events and the state.

The world is a 10 × 10 grid of 1 m cells with uniform terrain (1 J and 1 s per metre, no uncertainty), so a bid's
travel claim is the straight 8-connected line from the robot to the site, priced on the same beliefs Ω uses."""

from __future__ import annotations

import math
from collections.abc import Sequence

import msgspec
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import synthetic
from governor.derive.beliefs import cell_of
from governor.derive.cost import path_cost
from governor.derive.cost import exec_ticks
from governor.cycle import DecisionCycle, EpochInputs, Policy, Report
from governor.derive.ect import derive_ect
from governor.events import (
    AgentAnswered,
    BranchBlocked,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    EpochEnded,
    Event,
    FeedbackRecorded,
    HazardSeen,
    InputRejected,
    MissionDeclared,
    NodeGrounded,
    NodeTransitioned,
    Params,
    ProposalReceived,
    RepairScoped,
    RobotLost,
    SiteSeen,
    VerificationRecorded,
)
from governor.fold.draft import Draft
from governor.fold.forest_delta import refresh_ready
from governor.fold.evolve import apply, evolve, fold, initial_state
from governor.model import (
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    NodeState,
    ResourceSpec,
    RobotStatus,
    RobotSpec,
    Trigger,
    WorldSpec,
    grid_from_array,
)
from governor.proposals import Proposal, ProposalKind, TravelClaim, assignment
from governor.derive.scope import RepairScope, affected_scope, outside_scope_bytes
from governor.state.state import State
from governor.verify import verify
from peers.sources.repairer import ScopedRepairer

W = 10


def uniform_world(side: int = W) -> WorldSpec:
    ones, zeros = np.ones((side, side)), np.zeros((side, side))
    return WorldSpec(mu_e=grid_from_array(ones, 1.0), sigma_e=grid_from_array(zeros, 1.0),
                     mu_t=grid_from_array(ones, 1.0), sigma_t=grid_from_array(zeros, 1.0))


def site(x: int, y: int, caps: tuple[str, ...] = ("lift",), resources: tuple[str, ...] = (), work: float = 4.0,
         ) -> Attributes:
    return Attributes(x=x + 0.5, y=y + 0.5, caps=caps, work=work, energy=2.0, resources=resources)


def robot(rid: str, x: int, y: int, caps: tuple[str, ...] = ("lift",)) -> RobotSpec:
    return RobotSpec(id=rid, caps=caps, power=1.0, capacity=100.0, reserve=10.0, x=x + 0.5, y=y + 0.5,
                     sensor_radius=3.0)


def mission(nodes: Sequence[NodeSpec], robots: Sequence[RobotSpec], *, world: WorldSpec | None = None,
            resources: Sequence[str] = ("ws",)) -> State:
    decl = MissionDeclared(mission="m", scenario="hand", seed=0, method="ours", params=Params(),
                           nodes=tuple(nodes), robots=tuple(robots),
                           resources=tuple(ResourceSpec(id=r) for r in resources), world=world)
    return evolve(initial_state(), decl)


def two_trees(world: WorldSpec | None = None, **extra: Attributes) -> State:
    """Tree A with independent a and b, tree C with c; robots r1, r2 (lift) and r3 (lift, weld)."""
    attrs = {"a": site(2, 2), "b": site(6, 2), "c": site(2, 7), **extra}
    nodes = [NodeSpec(id="A", tree="A", executable=False), NodeSpec(id="C", tree="C", executable=False)]
    for nid, at in sorted(attrs.items()):
        nodes.append(NodeSpec(id=nid, parent="C" if nid == "c" else "A", tree="C" if nid == "c" else "A", attrs=at))
    return mission(nodes, [robot("r1", 1, 1), robot("r2", 8, 1), robot("r3", 1, 8, ("lift", "weld"))],
                   world=uniform_world() if world is None else world)


def line(a: int, b: int, side: int = W) -> tuple[int, ...]:
    """The straight 8-connected walk from cell a to cell b."""
    x, y, bx, by = a % side, a // side, b % side, b // side
    cells = [a]
    while (x, y) != (bx, by):
        x += (bx > x) - (bx < x)
        y += (by > y) - (by < y)
        cells.append(y * side + x)
    return tuple(cells)


def bid(s: State, pid: str, node: str, rid: str, *, cost: float | None = None, start: int | None = None,
        path: tuple[int, ...] | None = None) -> Proposal:
    """A well-formed single-robot assignment: claimed path, energy and ticks priced on beliefs."""
    r, n = s.board.robots[rid], s.forest.nodes[node]
    assert n.attrs is not None
    x, y, free = r.x, r.y, s.clock.tick
    if r.trace:
        last = max(r.trace, key=lambda e: e.end)
        prev = s.forest.nodes[last.node].attrs
        assert prev is not None
        x, y, free = prev.x, prev.y, max(free, last.end)
    if path is None:
        path = line(cell_of(s.belief.world, x, y), cell_of(s.belief.world, n.attrs.x, n.attrs.y)) if s.belief.world is not None else ()
    energy, ticks = path_cost(s, r, path, 1.0)
    a = free if start is None else start
    b = a + ticks + exec_ticks(n.attrs.work, [r.power], 1.0) + 1
    claim = TravelClaim(robot=rid, path=path, energy=energy, ticks=ticks, exec_energy=n.attrs.energy)
    return assignment(pid=pid, source=rid, version=s.version, node=node, coalition=(rid,), claims=(claim,),
                      start=a, end=b, resources=n.attrs.resources, cost=energy if cost is None else cost)


def feedback(s: State, rid: str, **kw: object) -> FeedbackRecorded:
    r = s.board.robots[rid]
    base: dict[str, object] = dict(epoch=s.clock.epoch, robot=rid, tick=s.clock.tick, x=r.x, y=r.y, energy=r.energy)
    base.update(kw)
    return FeedbackRecorded(**base)  # type: ignore[arg-type]


def report(s: State, rid: str, *bids: Proposal, **kw: object) -> Report:
    return Report(epoch=s.clock.epoch, feedback=feedback(s, rid, **kw), bids=bids)


class Run:
    """One mission driven epoch by epoch; keeps every event so a test can fold and inspect any prefix."""

    def __init__(self, state: State, cycle: DecisionCycle | None = None) -> None:
        self.start = state
        self.state = state
        self.cycle = cycle or DecisionCycle(Policy(), verify, repairer=ScopedRepairer())
        self.events: list[Event] = []
        self.tick = 0

    def open(self) -> State:
        self.tick += 10
        ev, self.state = self.cycle.open_epoch(self.state, self.tick)
        self.events += ev
        return self.state

    def close(self, *reports: Report, lost: tuple[str, ...] = (), proposals: tuple[Proposal, ...] = ()
              ) -> list[Event]:
        inputs = EpochInputs(reports={r.feedback.robot: r for r in reports}, lost=lost, proposals=proposals)
        return self.close_inputs(inputs)

    def close_inputs(self, inputs: EpochInputs) -> list[Event]:
        before = self.state
        ev, self.state = self.cycle.close_epoch(self.state, inputs)
        assert fold(before, ev) == self.state  # the events are exactly the transition
        self.events += ev
        return ev

    def epoch(self, *reports: Report, **kw: object) -> list[Event]:
        self.open()
        return self.close(*reports, **kw)  # type: ignore[arg-type]


def of(events: Sequence[Event], kind: type) -> list:  # type: ignore[type-arg]
    return [e for e in events if isinstance(e, kind)]


def commits(events: Sequence[Event]) -> list[Committed]:
    return of(events, Committed)


def verdicts_for(events: Sequence[Event], pid: str) -> list[VerificationRecorded]:
    return [e for e in of(events, VerificationRecorded) if e.verdict.proposal == pid]


def commit_assignment(run: Run, node: str, rid: str) -> None:
    """One epoch in which `rid` bids for `node` and the bid is committed."""
    s = run.open()
    ev = run.close(report(s, rid, bid(s, f"{node}-{rid}-{s.clock.epoch}", node, rid)))
    assert [c.proposal for c in commits(ev)] == [f"{node}-{rid}-{s.clock.epoch}"]


# -- Eq. 8: selection ----------------------------------------------------------------------------------------


def test_least_cost_valid_proposal_is_committed_and_a_same_node_rival_is_rejected_on_reverification() -> None:
    run = Run(two_trees())
    s = run.open()
    cheap, dear = bid(s, "cheap", "a", "r2", cost=3.0), bid(s, "dear", "a", "r1", cost=5.0)
    ev = run.close(report(s, "r1", dear), report(s, "r2", cheap))
    assert [c.proposal for c in commits(ev)] == ["cheap"]
    assert run.state.board.tasks["a"].owner == ("r2",)
    first, again = verdicts_for(ev, "dear")
    assert first.verdict.ok and not again.verdict.ok and "dep" in again.verdict.failed()
    assert "a" in again.nodes


def test_same_robot_rival_is_rejected_after_the_cheaper_commit() -> None:
    run = Run(two_trees())
    s = run.open()
    ev = run.close(report(s, "r1", bid(s, "r1-a", "a", "r1", cost=1.0), bid(s, "r1-b", "b", "r1", cost=2.0)))
    assert [c.proposal for c in commits(ev)] == ["r1-a"]
    assert not verdicts_for(ev, "r1-b")[-1].verdict.ok
    assert "temp" in verdicts_for(ev, "r1-b")[-1].verdict.failed()


def test_same_resource_rival_is_rejected_after_the_cheaper_commit() -> None:
    run = Run(two_trees(a=site(2, 2, resources=("ws",)), b=site(6, 2, resources=("ws",))))
    s = run.open()
    ev = run.close(report(s, "r1", bid(s, "r1-a", "a", "r1", cost=1.0)),
                   report(s, "r2", bid(s, "r2-b", "b", "r2", cost=2.0)))
    assert [c.proposal for c in commits(ev)] == ["r1-a"]
    last = verdicts_for(ev, "r2-b")[-1].verdict
    assert not last.ok and last.failed() == ("res",)
    assert [lk.node for lk in run.state.board.locks["ws"]] == ["a"]


def test_no_valid_proposal_means_no_commitment_and_the_epoch_still_closes() -> None:
    run = Run(two_trees(a=site(2, 2, caps=("weld",))))
    s = run.open()
    ev = run.close(report(s, "r1", bid(s, "r1-a", "a", "r1")))
    assert commits(ev) == []
    assert verdicts_for(ev, "r1-a")[-1].verdict.failed() == ("cap",)
    end = of(ev, EpochEnded)
    assert len(end) == 1 and end[0].commits == 0 and end[0].rejections == 1 and end[0].candidates == 1
    assert run.state.forest.nodes["a"].state is NodeState.READY


def test_a_policy_without_robot_bids_takes_no_bid_and_still_records_the_agents_answer() -> None:
    run = Run(two_trees(), DecisionCycle(Policy(robot_bids=False), verify, repairer=ScopedRepairer()))
    s = run.open()
    said = AgentAnswered(epoch=s.clock.epoch, source="agent", view_digest="v", outcome="ok")
    inputs = EpochInputs(reports={"r1": report(s, "r1", bid(s, "r1-a", "a", "r1"))}, answered=(said,))
    ev = run.close_inputs(inputs)
    assert of(ev, AgentAnswered) == [said] and len(of(ev, FeedbackRecorded)) == 1
    assert commits(ev) == [] and of(ev, ProposalReceived) == [] and verdicts_for(ev, "r1-a") == []
    assert of(ev, EpochEnded)[0].candidates == 0


# -- idempotency ---------------------------------------------------------------------------------------------


def test_a_resent_proposal_id_is_committed_at_most_once() -> None:
    run = Run(two_trees())
    s = run.open()
    p = bid(s, "once", "a", "r1")
    ev = run.close(report(s, "r1", p), proposals=(p,))
    assert [c.proposal for c in commits(ev)] == ["once"]
    s = run.open()
    again = bid(s, "once", "b", "r2")  # same id, fresh version, another node
    ev = run.close(report(s, "r2", again))
    assert commits(ev) == []
    verdict = verdicts_for(ev, "once")[-1].verdict
    assert verdict.failed() == ("dep",) and "committed" in verdict.checks[0].reason
    assert run.state.books.committed.keys() == {"once"} and run.state.forest.nodes["b"].state is NodeState.READY


# -- input rejections ----------------------------------------------------------------------------------------


def _rejected_nothing_applied(run: Run, inputs: EpochInputs, reason: str) -> None:
    before = run.state
    ev = run.close_inputs(inputs)
    rejected = of(ev, InputRejected)
    assert len(rejected) == 1 and rejected[0].reason.startswith(reason), rejected
    assert run.state.board.robots == before.board.robots and run.state.forest.nodes == before.forest.nodes and run.state.board.tasks == before.board.tasks
    assert not of(ev, FeedbackRecorded) and not of(ev, ProposalReceived) and not commits(ev)


def test_a_report_under_another_robots_identity_is_rejected() -> None:
    run = Run(two_trees())
    s = run.open()
    spoof = Report(epoch=s.clock.epoch, feedback=feedback(s, "r2", energy=1.0), bids=(bid(s, "x", "a", "r2"),))
    _rejected_nothing_applied(run, EpochInputs(reports={"r1": spoof}), "spoofed")


def test_a_stale_epoch_report_is_rejected() -> None:
    run = Run(two_trees())
    run.epoch()
    s = run.open()
    old = Report(epoch=s.clock.epoch - 1, feedback=feedback(s, "r1", epoch=s.clock.epoch - 1, energy=50.0),
                 bids=(bid(s, "x", "a", "r1"),))
    _rejected_nothing_applied(run, EpochInputs(reports={"r1": old}), "stale")


def test_nan_energy_is_rejected_as_malformed() -> None:
    run = Run(two_trees())
    s = run.open()
    _rejected_nothing_applied(run, EpochInputs(reports={"r1": report(s, "r1", energy=math.nan)}), "malformed")


def test_completion_of_a_node_the_reporter_does_not_own_is_rejected() -> None:
    run = Run(two_trees())
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r2", completed=("a",)))
    rejected = of(ev, InputRejected)
    assert [r.reason for r in rejected] == ["not owner: complete of 'a'"] and rejected[0].source == "r2"
    assert run.state.forest.nodes["a"].state is NodeState.COMMITTED and not of(ev, NodeTransitioned)
    assert run.state.books.inputs_rejected == {"not owner": 1}


# -- bounded repair ------------------------------------------------------------------------------------------


def _repair_commits_keep_outside_bytes(start: State, events: Sequence[Event]) -> int:
    """Fold `events`; at each repair commit, bytes outside its RepairScoped scope are unchanged (Prop. 2)."""
    d = Draft(start)
    scopes: dict[str, RepairScope] = {}
    checked = 0
    for e in events:
        if isinstance(e, RepairScoped):
            expect = affected_scope(d.state, derive_ect(d.state), e.disturbed)
            if e.reason == "disturbance" and e.units == expect.units:
                assert e.scope == expect.scope and e.boundary == expect.boundary
            scopes[e.repair] = RepairScope(version=d.state.version, disturbed=e.disturbed, disturbed_units=(),
                                           units=e.units, scope=e.scope, boundary=e.boundary)
        if isinstance(e, Committed) and e.repair is not None:
            before = outside_scope_bytes(d.state, scopes[e.repair])
            apply(d, e)
            assert outside_scope_bytes(d.state, scopes[e.repair]) == before, e.proposal
            checked += 1
        else:
            apply(d, e)
    return checked


def test_a_failed_node_is_repaired_inside_its_scope_and_nothing_outside_changes() -> None:
    run = Run(two_trees())
    commit_assignment(run, "a", "r1")
    commit_assignment(run, "c", "r3")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",), status=RobotStatus.BROKEN))
    (scoped,) = of(ev, RepairScoped)
    pre = fold(s, ev[: ev.index(scoped)])
    expect = affected_scope(pre, derive_ect(pre), ["a"])
    assert (scoped.disturbed, scoped.units, scoped.scope, scoped.boundary) == (
        expect.disturbed, expect.units, expect.scope, expect.boundary)
    assert "a" in scoped.scope and "c" not in scoped.scope and "commit:c" in scoped.boundary
    (fix,) = commits(ev)
    assert fix.repair == scoped.repair and fix.proposal_kind is ProposalKind.REPAIR and fix.coalition == ("r2",)
    assert set(_touched(fix)) <= set(scoped.scope)
    assert run.state.forest.nodes["a"].state is NodeState.COMMITTED and run.state.board.tasks["a"].owner == ("r2",)
    assert run.state.forest.nodes["c"] == s.forest.nodes["c"] and run.state.board.tasks["c"] == s.board.tasks["c"]
    assert _repair_commits_keep_outside_bytes(s, ev) == 1
    assert run.state.books.repairs[scoped.repair].status == "repaired"


def _touched(c: Committed) -> list[str]:
    return [ch.node for ch in c.delta_f.changes] + [t.node for t in c.delta_b.tasks]


class ScriptedRepairer:
    """A RepairSource that returns fixed stages and remembers which stages were asked."""

    def __init__(self, repair: object = (), fallback: object = ()) -> None:
        self.stages: list[str] = []
        self._repair, self._fallback = repair, fallback

    def propose_repair(self, state: State, scope: object, repair: str) -> list[Proposal]:
        self.stages.append("repair")
        return list(self._repair(state, repair)) if callable(self._repair) else []

    def fallback(self, state: State, scope: object, repair: str) -> list[Proposal]:
        self.stages.append("fallback")
        return list(self._fallback(state, repair)) if callable(self._fallback) else []


def _reassign(node: str, rid: str):  # type: ignore[no-untyped-def]
    def make(s: State, repair: str) -> list[Proposal]:
        base = bid(s, f"{repair}-{node}-{rid}", node, rid)
        from governor.proposals import ForestDelta, NodeChange

        pre = (NodeChange(node=node, trigger=Trigger.RETRY),) if s.forest.nodes[node].state is NodeState.FAILED else ()
        return [msgspec.structs.replace(base, kind=ProposalKind.REPAIR, repair=repair, scope=(node,),
                                        delta_f=ForestDelta(changes=pre + base.delta_f.changes))]
    return make


def _broken_reassign(node: str, rid: str):  # type: ignore[no-untyped-def]
    def make(s: State, repair: str) -> list[Proposal]:
        (p,) = _reassign(node, rid)(s, repair)
        return [msgspec.structs.replace(p, id=p.id + "-bad", coalition=(), cost=-1.0)]
    return make


def test_a_failed_node_is_not_handed_straight_back_to_the_robot_that_failed_it() -> None:
    run = Run(two_trees())
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))  # r1 stays healthy, idle and the nearest robot to a
    assert run.state.board.robots["r1"].status != "broken" and not run.state.board.robots["r1"].trace
    assert run.state.board.tasks["a"].failed_by == ("r1",)
    (fix,) = commits(ev)
    assert fix.proposal_kind is ProposalKind.REPAIR and "r1" not in fix.coalition
    assert run.state.board.tasks["a"].owner == fix.coalition


def test_when_repair_proposals_fail_the_fallback_in_the_same_scope_is_committed() -> None:
    rep = ScriptedRepairer(repair=_broken_reassign("a", "r2"), fallback=_reassign("a", "r2"))
    run = Run(two_trees(), DecisionCycle(Policy(), verify, repairer=rep))
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))
    assert rep.stages == ["repair", "fallback"]
    (fix,) = commits(ev)
    assert fix.proposal.endswith("-a-r2") and run.state.board.tasks["a"].owner == ("r2",)
    assert not verdicts_for(ev, fix.proposal + "-bad")[-1].verdict.ok
    assert _repair_commits_keep_outside_bytes(s, ev) == 1


def test_with_no_valid_repair_nor_fallback_the_work_is_deferred_to_the_frontier() -> None:
    rep = ScriptedRepairer()
    run = Run(two_trees(), DecisionCycle(Policy(), verify, repairer=rep))
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))
    assert rep.stages == ["repair", "fallback"]
    (defer,) = commits(ev)
    assert defer.proposal_kind is ProposalKind.DEFER and defer.repair is not None
    assert run.state.forest.nodes["a"].state is NodeState.READY and run.state.board.tasks["a"].owner == ()
    assert not of(ev, BranchBlocked)
    assert _repair_commits_keep_outside_bytes(s, ev) == 1


def test_when_even_the_deferral_is_invalid_the_branch_is_blocked() -> None:
    run = Run(two_trees(), DecisionCycle(Policy(), verify, repairer=ScriptedRepairer()))
    commit_assignment(run, "a", "r1")
    s = run.open()
    hazard = HazardSeen(cells=(cell_of(s.belief.world, 2.5, 2.5),), node="a", until=s.clock.tick + 100)
    ev = run.close(report(s, "r1", failed=("a",), observations=(hazard,)))
    assert commits(ev) == []
    defer = [v for v in of(ev, VerificationRecorded) if v.verdict.proposal.endswith("-defer")]
    assert defer and defer[-1].verdict.failed() == ("bd",) and "protective hold" in defer[-1].verdict.checks[-1].reason
    (blocked,) = of(ev, BranchBlocked)
    assert blocked.nodes == ("a",) and run.state.forest.nodes["a"].state is NodeState.BLOCKED
    assert run.state.books.repairs[blocked.repair].status == "blocked"


# -- hazards → constraints ------------------------------------------------------------------------------------


def test_a_hazard_in_sensor_range_becomes_a_hard_keepout_and_a_hold_on_the_site_until_it_expires() -> None:
    run = Run(two_trees())
    s = run.open()
    near = HazardSeen(cells=(cell_of(s.belief.world, 2.5, 2.5),), node="a", until=s.clock.tick + 15)
    ev = run.close(report(s, "r1", observations=(near,)))
    admitted = [e.constraint for e in of(ev, ConstraintAdmitted)]
    assert [c.status for c in admitted] == [ConstraintStatus.CANDIDATE, ConstraintStatus.PROTECTIVE]
    keepout, hold = admitted
    assert keepout.type == "keepout" and keepout.check == "sensor-covers" and hold.scope.nodes == ("a",)
    assert run.state.board.constraints[keepout.id].status is ConstraintStatus.VERIFIED_HARD
    # while it lives: a is off the frontier, and a path across the keepout is rejected by Ω_res / Ω_bd
    s = run.open()
    assert "a" not in _frontier(s) and "b" in _frontier(s)
    across = bid(s, "across", "b", "r1", path=line(cell_of(s.belief.world, 1.5, 1.5), cell_of(s.belief.world, 6.5, 2.5)))
    assert cell_of(s.belief.world, 2.5, 2.5) in across.claims[0].path
    ev = run.close(report(s, "r1", across))
    failed = verdicts_for(ev, "across")[-1].verdict.failed()
    assert failed and set(failed) <= {"res", "bd"} and commits(ev) == []
    s = run.open()
    assert s.clock.tick >= keepout.until
    ev = run.close()
    expired = {e.id for e in of(ev, ConstraintChanged) if e.status is ConstraintStatus.EXPIRED}
    assert expired == {keepout.id, hold.id}
    assert "a" in _frontier(run.open())


def _with_window(since: int, until: int) -> State:
    """two_trees plus a declared site-operations window over a's site (2, 2) from `since` to `until`."""
    base = two_trees()
    cells = (cell_of(base.belief.world, 2.5, 2.5),)
    window = Constraint(id="notice-f1", type="keepout", scope=ConstraintScope(cells=cells), guard="window",
                        since=since, until=until, check="site-notice", source="site-ops",
                        status=ConstraintStatus.CANDIDATE, safety_critical=True)
    decl = MissionDeclared(mission="m", scenario="hand", seed=0, method="ours", params=Params(),
                           nodes=tuple(NodeSpec(id=n.id, parent=n.parent, tree=n.tree, executable=n.executable,
                                                attrs=n.attrs) for n in (base.forest.nodes[k] for k in ("A", "C", "a", "b", "c"))),
                           robots=tuple(robot(*r) for r in (("r1", 1, 1), ("r2", 8, 1), ("r3", 1, 8, ("lift", "weld")))),
                           resources=(ResourceSpec(id="ws"),), world=base.belief.world, constraints=(window,))
    return evolve(initial_state(), decl)


def test_a_declared_window_is_hard_only_while_open_and_holds_the_site_under_it() -> None:
    run = Run(_with_window(since=25, until=45))
    s = run.open()  # tick 10: not open yet — a path across is fine as far as the window goes
    assert s.board.constraints["notice-f1"].status is ConstraintStatus.CANDIDATE and "a" in _frontier(s)
    early = bid(s, "early", "b", "r1", path=line(cell_of(s.belief.world, 1.5, 1.5), cell_of(s.belief.world, 6.5, 2.5)))
    ev = run.close(report(s, "r1", early))
    assert [c.proposal for c in commits(ev)] == ["early"]
    run.open()
    run.close()  # tick 20: still closed
    assert run.state.board.constraints["notice-f1"].status is ConstraintStatus.CANDIDATE
    s = run.open()  # tick 30: the window is open
    ev = run.close()
    changed = [(e.id, e.status, e.reason) for e in of(ev, ConstraintChanged)]
    assert ("notice-f1", ConstraintStatus.VERIFIED_HARD, "site-notice: window open") in changed
    (hold,) = [e.constraint for e in of(ev, ConstraintAdmitted)]
    assert hold.status is ConstraintStatus.PROTECTIVE and hold.scope.nodes == ("a",) and hold.until == 45
    s = run.open()  # tick 40: a is held off the frontier and nothing may cross the window
    assert "a" not in _frontier(s)
    across = bid(s, "across", "c", "r3", path=line(cell_of(s.belief.world, 1.5, 7.5), cell_of(s.belief.world, 2.5, 2.5)))
    ev = run.close(report(s, "r3", across))
    assert commits(ev) == [] and verdicts_for(ev, "across")[-1].verdict.failed()
    s = run.open()  # tick 50: over
    ev = run.close()
    expired = {e.id for e in of(ev, ConstraintChanged) if e.status is ConstraintStatus.EXPIRED}
    assert expired == {"notice-f1", hold.id}
    assert "a" in _frontier(run.open())


def test_a_window_that_is_not_a_map_keepout_is_rejected_when_it_opens() -> None:
    bad = _with_window(since=5, until=100)
    con = bad.board.constraints["notice-f1"]
    bad.board.constraints["notice-f1"] = msgspec.structs.replace(con, scope=ConstraintScope(cells=(10**6,)))
    run = Run(bad)
    run.open()
    ev = run.close()
    assert [(e.status, e.reason) for e in of(ev, ConstraintChanged)] == [
        (ConstraintStatus.REJECTED, "site-notice: not a map keepout")]
    assert not of(ev, ConstraintAdmitted)


def _frontier(s: State) -> tuple[str, ...]:
    from governor.derive.frontier import frontier

    return frontier(s)


def test_a_hazard_beyond_the_reporters_sensor_is_held_protective_until_it_ends() -> None:
    """Not verified (the sensor does not cover it), not dismissed either: no path may enter it until it expires."""
    from governor.derive.beliefs import forbidden_cells

    run = Run(two_trees())
    s = run.open()
    cell = cell_of(s.belief.world, 8.5, 8.5)
    far = HazardSeen(cells=(cell,), node="c", until=s.clock.tick + 50)
    ev = run.close(report(s, "r1", observations=(far,)))
    (cand,) = [e.constraint for e in of(ev, ConstraintAdmitted)]
    assert run.state.board.constraints[cand.id].status is ConstraintStatus.PROTECTIVE
    assert [e.reason for e in of(ev, ConstraintChanged)] == ["outside sensor range: held protective until it expires"]
    assert cell in forbidden_cells(run.state)


def test_a_hazard_beyond_the_reporters_sensor_without_an_end_is_rejected() -> None:
    run = Run(two_trees())
    s = run.open()
    far = HazardSeen(cells=(cell_of(s.belief.world, 8.5, 8.5),), node="c", until=None)
    ev = run.close(report(s, "r1", observations=(far,)))
    (cand,) = [e.constraint for e in of(ev, ConstraintAdmitted)]
    assert run.state.board.constraints[cand.id].status is ConstraintStatus.REJECTED
    assert [e.reason for e in of(ev, ConstraintChanged)] == ["outside sensor range and without an end"]
    assert "c" in _frontier(run.open())


# -- delayed grounding and surveys ----------------------------------------------------------------------------


def _with_unknown(policy: Policy = Policy()) -> Run:
    nodes = [NodeSpec(id="A", tree="A", executable=False),
             NodeSpec(id="a", parent="A", tree="A", attrs=site(2, 2)),
             NodeSpec(id="u", parent="A", tree="A", expandable=True, contract=Contract(site_hint=(5.5, 5.5)))]
    return Run(mission(nodes, [robot("r1", 1, 1), robot("r2", 8, 1)], world=uniform_world()),
               DecisionCycle(policy, verify, repairer=ScopedRepairer()))


def test_a_site_observation_grounds_an_ungrounded_node() -> None:
    run = _with_unknown()
    s = run.open()
    ob = SiteSeen(node="u", attrs=site(5, 5))
    ev = run.close(report(s, "r1", observations=(ob,)))
    (g,) = of(ev, NodeGrounded)
    assert g.node == "u" and g.source == "r1"
    assert run.state.forest.nodes["u"].attrs == site(5, 5) and run.state.forest.nodes["u"].state is NodeState.READY


def test_a_composite_grounding_inserts_the_children() -> None:
    run = _with_unknown()
    s = run.open()
    kids = (NodeSpec(id="u.1", parent="u", tree="A", attrs=site(5, 5)),
            NodeSpec(id="u.2", parent="u", tree="A", preds=("u.1",), attrs=site(6, 5)))
    ev = run.close(report(s, "r1", observations=(SiteSeen(node="u", expansion=kids),)))
    assert len(of(ev, NodeGrounded)) == 1
    st = run.state
    assert not st.forest.nodes["u"].executable and st.forest.nodes["u"].children == ("u.1", "u.2") and "u" not in st.board.tasks
    assert st.forest.nodes["u.1"].state is NodeState.READY and st.forest.nodes["u.2"].state is NodeState.OPEN


def test_static_forest_mode_ignores_grounding() -> None:
    run = _with_unknown(Policy(forest="static"))
    s = run.open()
    ev = run.close(report(s, "r1", observations=(SiteSeen(node="u", attrs=site(5, 5)),)))
    assert not of(ev, NodeGrounded) and run.state.forest.nodes["u"].attrs is None
    assert not [c for c in commits(ev) if c.proposal_kind is ProposalKind.DIAGNOSE]


def test_a_survey_is_inserted_for_an_ungrounded_node_whose_predecessors_are_done() -> None:
    run = _with_unknown()
    run.open()
    ev = run.close()
    (survey,) = commits(ev)
    assert survey.proposal_kind is ProposalKind.DIAGNOSE and survey.proposal == "survey-diag.u.0"
    diag = run.state.forest.nodes["diag.u.0"]
    assert diag.parent == "A" and diag.state is NodeState.READY and diag.attrs is not None
    assert (diag.attrs.x, diag.attrs.y) == (5.5, 5.5)
    # the survey is not offered twice while it is pending
    run.open()
    assert not commits(run.close())


def test_no_survey_while_a_predecessor_is_unfinished() -> None:
    nodes = [NodeSpec(id="A", tree="A", executable=False),
             NodeSpec(id="a", parent="A", tree="A", attrs=site(2, 2)),
             NodeSpec(id="u", parent="A", tree="A", preds=("a",), contract=Contract(site_hint=(5.5, 5.5)))]
    run = Run(mission(nodes, [robot("r1", 1, 1)], world=uniform_world()))
    run.open()
    assert commits(run.close()) == []


# -- robot lost and repair policies ---------------------------------------------------------------------------


def test_a_lost_robots_commitments_are_repaired() -> None:
    run = Run(two_trees())
    commit_assignment(run, "a", "r1")
    commit_assignment(run, "c", "r3")
    s = run.open()
    ev = run.close(lost=("r1",))
    assert [e.robot for e in of(ev, RobotLost)] == ["r1"]
    (scoped,) = of(ev, RepairScoped)
    assert scoped.disturbed == ("a",)
    (fix,) = commits(ev)
    assert fix.repair == scoped.repair and run.state.board.tasks["a"].owner == ("r2",)
    assert run.state.board.robots["r1"].status == "lost" and run.state.board.robots["r1"].trace == ()
    assert run.state.forest.nodes["c"] == s.forest.nodes["c"]
    assert _repair_commits_keep_outside_bytes(s, ev) == 1
    # a lost robot's later report is refused
    s = run.open()
    assert [r.reason for r in of(run.close(report(s, "r1")), InputRejected)] == ["robot was declared lost"]


def test_repair_none_leaves_failed_work_failed() -> None:
    run = Run(two_trees(), DecisionCycle(Policy(repair="none"), verify, repairer=ScopedRepairer()))
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))
    assert not of(ev, RepairScoped) and not [c for c in commits(ev) if c.repair is not None]
    assert run.state.forest.nodes["a"].state is NodeState.FAILED
    run.epoch()
    assert run.state.forest.nodes["a"].state is NodeState.FAILED


def test_repair_none_releases_a_lost_robots_work_without_a_repair() -> None:
    run = Run(two_trees(), DecisionCycle(Policy(repair="none"), verify, repairer=ScopedRepairer()))
    commit_assignment(run, "a", "r1")
    run.open()
    ev = run.close(lost=("r1",))
    assert not of(ev, RepairScoped)
    assert run.state.forest.nodes["a"].state is NodeState.READY


def test_global_repair_scopes_every_node_not_completed() -> None:
    run = Run(two_trees(), DecisionCycle(Policy(repair="global"), verify, repairer=ScopedRepairer()))
    commit_assignment(run, "c", "r3")
    s = run.open()
    ev = run.close(report(s, "r3", completed=("c",)))
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))
    (scoped,) = of(ev, RepairScoped)
    want = tuple(sorted(n for n, v in s.forest.nodes.items() if v.state is not NodeState.COMPLETED))
    assert scoped.scope == want and "c" not in want and {"a", "b", "A"} <= set(want)


# -- Proposition 2 on real repairs ---------------------------------------------------------------------------


def _synthetic(seed: int, cut: int) -> State:
    side = 51
    ones, zeros = np.ones((side, side)), np.zeros((side, side))
    world = WorldSpec(mu_e=grid_from_array(ones, 1.0), sigma_e=grid_from_array(0.2 * ones, 1.0),
                      mu_t=grid_from_array(ones, 1.0), sigma_t=grid_from_array(zeros, 1.0))
    decl = msgspec.structs.replace(synthetic.declaration(nodes=30, robots=6, seed=seed), world=world)
    s = evolve(initial_state(), decl)
    return fold(s, list(synthetic.drive(s, seed=seed, max_events=cut)))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 500), cut=st.integers(20, 160), kind=st.sampled_from(["fail", "lost", "broken"]),
       pick=st.integers(0, 1000))
def test_repair_commits_leave_everything_outside_the_scope_byte_identical(seed: int, cut: int, kind: str,
                                                                          pick: int) -> None:
    s0 = _synthetic(seed, cut)
    active = sorted(n for n, v in s0.forest.nodes.items() if v.state in (NodeState.COMMITTED, NodeState.RUNNING))
    if not active:
        return
    node = active[pick % len(active)]
    owner = s0.board.tasks[node].owner[0]
    run = Run(s0)
    run.tick = s0.clock.tick
    s = run.open()
    if kind == "lost":
        ev = run.close(lost=(owner,))
    elif kind == "broken":
        ev = run.close(report(s, owner, status=RobotStatus.BROKEN))
    else:
        ev = run.close(report(s, owner, failed=(node,)))
    (scoped,) = of(ev, RepairScoped)
    assert node in scoped.disturbed
    assert _repair_commits_keep_outside_bytes(s, ev) >= 1 or of(ev, BranchBlocked)


# -- evolve: readiness follows a halted composite -------------------------------------------------------------


def test_freezing_or_blocking_a_composite_takes_readiness_from_its_children_and_thawing_gives_it_back() -> None:
    s = two_trees()
    assert s.forest.nodes["a"].state is NodeState.READY
    for halt, resume in ((Trigger.FREEZE, Trigger.THAW), (Trigger.BLOCK, Trigger.UNBLOCK)):
        held = evolve(s, NodeTransitioned(node="A", trigger=halt, tick=0))
        assert held.forest.nodes["a"].state is NodeState.OPEN and held.forest.nodes["b"].state is NodeState.OPEN
        assert held.forest.nodes["c"].state is NodeState.READY
        back = evolve(held, NodeTransitioned(node="A", trigger=resume, tick=0))
        assert back.forest.nodes["a"].state is NodeState.READY and back.forest.nodes["b"].state is NodeState.READY


def test_readiness_kept_by_each_event_equals_a_full_refresh() -> None:
    """The narrowed refreshes of evolve (after a completion only successors are looked at) leave nothing that a
    full readiness pass would still change, at every step of a synthetic drive with grounding and completions."""
    for seed in (0, 1, 2):
        s = evolve(initial_state(), synthetic.declaration(nodes=60, robots=5, seed=seed))
        d = Draft(s)
        for e in synthetic.drive(s, seed=seed, max_events=600):
            apply(d, e)
            check = Draft(d.state)
            refresh_ready(check)
            assert check.state.forest.nodes == d.state.forest.nodes, e


def test_the_three_node_sets_of_a_proposal_nest_written_inside_subject_inside_named() -> None:
    from governor.proposals import ForestDelta, PredEdge, delta_nodes, nodes_of, written_nodes

    p = assignment(pid="x", source="r0", version=0, node="a", coalition=("r0",), start=0, end=5,
                   claims=(TravelClaim(robot="r0", path=(1,), energy=1.0, ticks=1, exec_energy=1.0),),
                   resources=("ws",), scope=("a", "A"))
    p = msgspec.structs.replace(p, delta_f=ForestDelta(changes=p.delta_f.changes,
                                                       add_preds=(PredEdge(node="b", pred="a"),)))
    assert written_nodes(p.delta_f, p.delta_b) == {"a"}
    assert nodes_of(p) == ("A", "a")
    assert delta_nodes(p.delta_f, p.delta_b) == {"a", "b"}


def test_a_policy_takes_its_modes_by_value_and_encodes_them_as_the_same_strings() -> None:
    import pytest

    from governor.cycle import RepairMode
    from governor.model import BlackboardMode

    p = Policy(name="flat-bb", repair="global", blackboard="flat")  # type: ignore[arg-type]
    assert p.repair is RepairMode.GLOBAL and p.blackboard is BlackboardMode.FLAT
    assert msgspec.json.decode(msgspec.json.encode(p)) == {
        "name": "flat-bb", "gate": "full", "repair": "global", "forest": "evolving", "blackboard": "flat",
        "stall_epochs": 40, "surveys_per_epoch": 2, "robot_bids": True}
    with pytest.raises(ValueError):
        Policy(repair="globl")  # type: ignore[arg-type]


def test_the_arrival_checks_refuse_a_forged_source_and_another_epoch_once() -> None:
    from governor.cycle import intake
    from governor.messages import ProposalMessage

    run = Run(two_trees())
    s = run.open()
    rep = Report(epoch=s.clock.epoch, feedback=feedback(s, "r1"), bids=(bid(s, "x", "a", "r1"), bid(s, "y", "a", "r2")))
    assert intake.stale_report(rep, s.clock.epoch) is None
    assert intake.stale_report(rep, s.clock.epoch + 1) == f"stale: report for epoch {s.clock.epoch}, open epoch is {s.clock.epoch + 1}"
    kept, why = intake.forged_bids("r1", rep)
    assert [b.id for b in kept.bids] == ["x"] and why == "spoofed: bids claim source 'r2'"
    assert intake.forged_bids("r1", kept) == (kept, None)
    msg = ProposalMessage(epoch=s.clock.epoch, proposal=bid(s, "y", "a", "r2"))
    assert intake.proposal_refusal("r2", msg, s.clock.epoch) is None
    assert intake.proposal_refusal("r1", msg, s.clock.epoch) == "spoofed: proposal claims source 'r2'"
    assert intake.proposal_refusal("r2", msg, s.clock.epoch + 1).startswith("stale: proposal for epoch")


def test_a_report_whose_feedback_is_about_another_epoch_is_refused_when_recorded() -> None:
    run = Run(two_trees())
    run.epoch()
    s = run.open()
    odd = Report(epoch=s.clock.epoch, feedback=feedback(s, "r1", epoch=s.clock.epoch - 1, energy=50.0),
                 bids=(bid(s, "x", "a", "r1"),))
    _rejected_nothing_applied(run, EpochInputs(reports={"r1": odd}), "stale")


# -- instrumentation: proposal generation is timed apart from the decision ---------------------------------------


class _Clock:
    """A wall clock the test moves by hand: each reading costs 0.001 s, a slow source adds its own seconds."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 0.001
        return self.now


class _SlowAllocator:
    name = "slow"

    def __init__(self, clock: _Clock, seconds: float) -> None:
        self.clock, self.seconds = clock, seconds

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]:
        self.clock.now += self.seconds
        return [bid(state, f"slow-{state.clock.epoch}", "a", "r1")] if "a" in frontier else []


def test_an_allocators_time_is_proposal_time_and_not_decision_time() -> None:
    clock = _Clock()
    cycle = DecisionCycle(Policy(), verify, allocators=[_SlowAllocator(clock, 5.0)], clock=clock)
    run = Run(two_trees(), cycle)
    s = run.open()
    ev = run.close(report(s, "r1"), report(s, "r2"), report(s, "r3"))
    assert [c.proposal for c in commits(ev)] == ["slow-1"]
    assert cycle.stats.t_propose >= 5.0
    assert 0 < cycle.stats.t_decide < 1.0  # the governor's own work, the 5 s of the allocator left out


def test_a_repair_sources_time_is_proposal_time_and_not_repair_or_decision_time() -> None:
    clock = _Clock()

    def slow_reassign(s: State, repair: str) -> list[Proposal]:
        clock.now += 3.0
        return _reassign("a", "r2")(s, repair)

    cycle = DecisionCycle(Policy(), verify, repairer=ScriptedRepairer(repair=slow_reassign), clock=clock)
    run = Run(two_trees(), cycle)
    commit_assignment(run, "a", "r1")
    s = run.open()
    ev = run.close(report(s, "r1", failed=("a",)))
    assert run.state.board.tasks["a"].owner == ("r2",) and commits(ev)
    assert cycle.stats.t_propose >= 3.0
    assert 0 < cycle.stats.t_repair < 1.0 and 0 < cycle.stats.t_decide < 1.0
