"""The verifier Ω told as small mission stories on a 10 × 10 belief map: each predicate accepts a sound assignment
and rejects a broken one with a reason that names what is wrong."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from governor.derive.beliefs import cell_center, cell_of, path_ok
from governor.derive.cost import path_cost
from governor.derive.cost import assignment_cost, exec_ticks
from governor.events import committed, FeedbackRecorded, MissionDeclared, NodeTransitioned, Params, TerrainMeasured
from governor.fold.evolve import evolve, initial_state
from governor.model import (
    Anchor,
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    ResourceSpec,
    RobotSpec,
    Trigger,
    WorldSpec,
    grid_from_array,
)
from governor.proposals import (
    PREDICATES,
    BlackboardDelta,
    ConstraintChange,
    ForestDelta,
    NodeChange,
    Proposal,
    ProposalKind,
    TravelClaim,
    assignment,
)
from governor.state.state import State
from governor.verify import verify, verify_all

W = H = 10
replace = msgspec.structs.replace


def world(blocked: tuple[int, ...] = (54,)) -> WorldSpec:
    """μ_E = 1 J/m, σ_E = 0.5, μ_T = 1 s/m, σ_T = 0: with β = 1 an axis step costs 1.5 J and 1 s."""
    ones = np.ones((H, W))
    return WorldSpec(
        mu_e=grid_from_array(ones, 1.0),
        sigma_e=grid_from_array(0.5 * ones, 1.0),
        mu_t=grid_from_array(ones, 1.0),
        sigma_t=grid_from_array(0 * ones, 1.0),
        blocked=blocked,
    )


def site(cell: int) -> tuple[float, float]:
    return ((cell % W) + 0.5, (cell // W) + 0.5)


def task(nid: str, cell: int, caps: tuple[str, ...], **kw: object) -> NodeSpec:
    x, y = site(cell)
    contract = kw.pop("contract", Contract())
    preds = kw.pop("preds", ())
    attrs = Attributes(x=x, y=y, caps=caps, work=4.0, energy=2.0, **kw)  # type: ignore[arg-type]
    return NodeSpec(id=nid, parent="T", tree="T", preds=preds, attrs=attrs, contract=contract)  # type: ignore[arg-type]


def mission(**extra: object) -> State:
    nodes = (
        NodeSpec(id="T", tree="T", executable=False),
        task("a", 3, ("lift",), resources=("ws",)),
        task("b", 5, ("lift",), preds=("a",)),
        task("c", 7, ("lift", "weld"), team=2),
        task("d", 2, ("lift",), contract=Contract(anchor=Anchor(earliest=0, deadline=12))),
        task("e", 4, ("lift",), resources=("ws",)),
        task("f", 65, ("lift",)),
    )
    robots = (
        RobotSpec(id="r1", caps=("lift",), power=1.0, capacity=100.0, reserve=10.0, x=0.5, y=0.5),
        RobotSpec(id="r2", caps=("weld",), power=1.0, capacity=100.0, reserve=10.0, x=9.5, y=0.5),
    )
    decl = MissionDeclared(
        mission="m",
        scenario="grid",
        seed=0,
        method="ours",
        params=Params(beta=1.0, gamma=1.0, tick_s=1.0),
        nodes=nodes,
        robots=robots,
        resources=(ResourceSpec(id="ws"),),
        world=world(),
        constraints=extra.get("constraints", ()),  # type: ignore[arg-type]
    )
    return evolve(initial_state(), decl)


def line(a: int, b: int) -> tuple[int, ...]:
    """Cells from a to b along row 0 (or any straight 8-connected line)."""
    ax, ay, bx, by = a % W, a // W, b % W, b // W
    cells = [a]
    x, y = ax, ay
    while (x, y) != (bx, by):
        x += (bx > x) - (bx < x)
        y += (by > y) - (by < y)
        cells.append(y * W + x)
    return tuple(cells)


def claim(s: State, rid: str, path: tuple[int, ...], node: str) -> TravelClaim:
    e, t = path_cost(s, s.board.robots[rid], path, 1.0)
    attrs = s.forest.nodes[node].attrs
    assert attrs is not None
    return TravelClaim(robot=rid, path=path, energy=e, ticks=t, exec_energy=attrs.energy)


def assign(
    s: State,
    node: str,
    members: dict[str, tuple[int, ...]],
    *,
    start: int = 0,
    length: int = 20,
    pid: str = "p1",
    **kw: object,
) -> Proposal:
    claims = tuple(claim(s, r, path, node) for r, path in members.items())
    attrs = s.forest.nodes[node].attrs
    assert attrs is not None
    return assignment(
        pid=pid,
        source=next(iter(members)),
        version=s.version,
        node=node,
        coalition=tuple(members),
        claims=claims,
        start=start,
        end=start + length,
        resources=attrs.resources,
        **kw,  # type: ignore[arg-type]
    )


def commit(s: State, p: Proposal) -> State:
    return evolve(
        s,
        committed(p, epoch=s.clock.epoch, tick=s.clock.tick),
    )


def failing(s: State, p: Proposal) -> dict[str, str]:
    v = verify(p, s)
    assert [c.predicate for c in v.checks] == list(PREDICATES)
    assert v.ok == (not any(not c.ok for c in v.checks))
    return {c.predicate: c.reason for c in v.checks if not c.ok}


# -- beliefs and cost -------------------------------------------------------------------------------------------


def test_the_belief_map_prices_axis_and_diagonal_steps_and_skips_the_start_cell() -> None:
    s = mission()
    assert cell_of(s.belief.world, 3.2, 0.9) == 3 and cell_center(s.belief.world, 13) == (3.5, 1.5)  # type: ignore[arg-type]
    r1 = s.board.robots["r1"]
    assert path_cost(s, r1, (0,), 1.0) == (0.0, 0)
    assert path_cost(s, r1, (0, 1, 2, 3), 1.0) == (4.5, 3)
    e, t = path_cost(s, r1, (0, 11), 1.0)
    assert math.isclose(e, 1.5 * math.sqrt(2)) and t == 2
    assert path_ok(s, (0, 1, 2)) is None
    assert "8-neighbour" in (path_ok(s, (0, 2)) or "")
    assert "blocked" in (path_ok(s, (44, 54, 64)) or "")
    assert "off the map" in (path_ok(s, (99, 100)) or "")
    with pytest.raises(ValueError):
        cell_of(s.belief.world, -1.0, 0.0)  # type: ignore[arg-type]


def test_measured_terrain_is_fused_with_the_prior() -> None:
    s = mission()
    sensed = msgspec.structs.replace(s.belief.world, sensor_sigma_e=0.5, sensor_sigma_t=0.5)
    s = evolve(
        msgspec.structs.replace(s, belief=msgspec.structs.replace(s.belief, world=sensed)),
        FeedbackRecorded(
            epoch=0, robot="r1", tick=0, x=0.5, y=0.5, energy=100.0,
            observations=(TerrainMeasured(cells=(1,), values=(3.0, 2.0)),),
        ),
    )
    # μ_E: (1/0.25 + 3/0.25) / (1/0.25 + 1/0.25) = 2, σ_E = √(1/8); μ_T has σ_T = 0 (certain) and stays 1
    e, ticks = path_cost(s, s.board.robots["r1"], (0, 1, 2), 1.0)
    assert e == pytest.approx(2.0 + math.sqrt(1 / 8) + 1.5) and ticks == 2


def test_assignment_cost_is_travel_energy_plus_weighted_execution_time() -> None:
    s = mission()
    c = claim(s, "r1", line(0, 3), "a")
    assert assignment_cost(s, "a", ("r1",), (c,), Params(gamma=2.0)) == pytest.approx(4.5 + 2.0 * 4.0)
    assert exec_ticks(5.0, [1.0, 1.0], 1.0) == 3 and exec_ticks(0.0, [], 1.0) == 0


# -- one passing and one failing case per predicate -------------------------------------------------------------


def test_a_sound_assignment_passes_every_predicate_and_commits() -> None:
    s = mission()
    p = assign(s, "a", {"r1": line(0, 3)})
    assert failing(s, p) == {}
    after = commit(s, p)
    assert after.forest.nodes["a"].state.value == "committed" and after.board.locks["ws"][0].node == "a"


def test_dep_rejects_a_repeat_a_stale_fence_and_an_unfinished_predecessor() -> None:
    s = mission()
    p = assign(s, "a", {"r1": line(0, 3)})
    s2 = commit(s, p)
    assert "already committed" in failing(s2, p)["dep"]
    s3 = replace(s, clock=replace(s.clock, epoch_version=s.version + 1), version=s.version + 2)
    assert "stale" in failing(s3, p)["dep"]
    assert "future" in failing(s, replace(p, version=s.version + 5))["dep"]
    q = assign(s, "b", {"r1": line(0, 5)}, pid="p2")
    assert "waits on predecessor a" in failing(s, q)["dep"]


def test_dep_rejects_illegal_triggers_and_cycles() -> None:
    s = mission()
    p = Proposal(
        id="x", kind=ProposalKind.REPAIR, source="t", version=s.version, scope=("a", "b"),
        delta_f=ForestDelta(changes=(NodeChange(node="a", trigger=Trigger.COMPLETE),)),
    )
    assert "not a proposal trigger" in failing(s, p)["dep"]
    from governor.proposals import PredEdge

    cyc = replace(p, delta_f=ForestDelta(add_preds=(PredEdge(node="a", pred="b"),)))
    assert "cycle" in failing(s, cyc)["dep"]


def test_cap_rejects_a_robot_without_the_capability_and_a_too_small_team() -> None:
    s = mission()
    assert "lacks lift" in failing(s, assign(s, "a", {"r2": line(9, 3)}))["cap"]
    assert "needs a team of 2" in failing(s, assign(s, "c", {"r1": line(0, 7)}, length=30))["cap"]
    both = assign(s, "c", {"r1": line(0, 7), "r2": line(9, 7)}, length=30)
    assert failing(s, both) == {}


def test_eng_rejects_an_optimistic_claim_a_wrong_start_and_an_empty_battery() -> None:
    s = mission()
    p = assign(s, "a", {"r1": line(0, 3)})
    cheap = replace(p, claims=(replace(p.claims[0], energy=1.0),))
    assert "claims E_trav 1" in failing(s, cheap)["eng"]
    wrong = assign(s, "a", {"r1": line(1, 3)})
    assert "not at its believed cell" in failing(s, wrong)["eng"]
    low = evolve(s, FeedbackRecorded(epoch=0, robot="r1", tick=0, x=0.5, y=0.5, energy=15.0))
    reason = failing(low, assign(low, "a", {"r1": line(0, 3)}))["eng"]
    assert "r1 needs 16.5" in reason and "has 15" in reason
    nan = replace(p, claims=(replace(p.claims[0], energy=float("nan")),))
    assert "not a finite" in failing(s, nan)["eng"]


def test_temp_rejects_a_short_interval_a_missed_deadline_and_a_trace_overlap() -> None:
    s = mission()
    assert failing(s, assign(s, "a", {"r1": line(0, 3)}, length=7)) == {}
    assert "needs 3 travel + 4 work ticks" in failing(s, assign(s, "a", {"r1": line(0, 3)}, length=6))["temp"]
    assert "after its deadline 12" in failing(s, assign(s, "d", {"r1": line(0, 2)}, length=13))["temp"]
    s2 = commit(s, assign(s, "a", {"r1": line(0, 3)}))
    overlap = assign(s2, "f", {"r1": line(3, 65)}, start=5, pid="p2")
    assert "overlaps r1's entry a" in failing(s2, overlap)["temp"]
    after = assign(s2, "f", {"r1": line(3, 65)}, start=20, pid="p3")
    assert failing(s2, after) == {}


def test_res_rejects_a_lock_conflict_a_missing_lock_and_a_blocked_path() -> None:
    s = mission()
    s2 = commit(s, assign(s, "a", {"r1": line(0, 3)}))
    rival = evolve(s2, FeedbackRecorded(epoch=0, robot="r2", tick=0, x=4.5, y=0.5, energy=100.0))
    rival = replace(rival, board=replace(rival.board, robots={
        **rival.board.robots, "r2": replace(rival.board.robots["r2"], caps=("lift", "weld"))}))
    conflict = assign(rival, "e", {"r2": (4,)}, pid="p2")
    assert "ws is locked by a (predicted [0, 20), held until done)" in failing(rival, conflict)["res"]
    later = assign(rival, "e", {"r2": (4,)}, start=20, pid="p3")
    assert "held until done" in failing(rival, later)["res"]  # an active holder may overrun its prediction
    done = evolve(rival, NodeTransitioned(node="a", trigger=Trigger.COMPLETE, tick=20))
    assert failing(done, replace(later, version=done.version)) == {}
    p = assign(s, "a", {"r1": line(0, 3)})
    nolock = replace(p, delta_b=replace(p.delta_b, locks_add=()))
    assert "has no lock on ws" in failing(s, nolock)["res"]
    blocked = assign(s, "f", {"r1": (0, 11, 22, 33, 44, 54, 65)}, pid="p4")
    assert "cell 54 is known blocked" in failing(s, blocked)["res"]


def test_bd_rejects_touching_completed_work_leaving_scope_and_a_protective_hold() -> None:
    s = mission()
    p = assign(s, "a", {"r1": line(0, 3)})
    assert "outside its scope" in failing(s, replace(p, scope=("b",)))["bd"]
    s2 = commit(s, p)
    s2 = evolve(s2, NodeTransitioned(node="a", trigger=Trigger.COMPLETE, tick=5))
    touch = Proposal(
        id="t", kind=ProposalKind.DEFER, source="x", version=s2.version, scope=("a",),
        delta_b=BlackboardDelta(tasks=()),
        delta_f=ForestDelta(changes=(NodeChange(node="a", trigger=Trigger.FREEZE),)),
    )
    assert "touches completed node a" in failing(s2, touch)["bd"]
    hold = Constraint(
        id="h1", type="keepout", scope=ConstraintScope(nodes=("f",)), status=ConstraintStatus.PROTECTIVE
    )
    s3 = mission(constraints=(hold,))
    assert "under protective hold h1" in failing(s3, assign(s3, "f", {"r1": line(0, 65)}))["bd"]
    relax = Proposal(
        id="r", kind=ProposalKind.RELAX, source="x", version=s3.version,
        delta_b=BlackboardDelta(
            constraints_change=(ConstraintChange(id="h1", status=ConstraintStatus.EXPIRED),)
        ),
    )
    assert "may not weaken protective constraint h1" in failing(s3, relax)["bd"]


def test_a_protective_hold_on_cells_fences_the_path_and_a_repair_must_stay_in_scope() -> None:
    hold = Constraint(
        id="h2", type="keepout", scope=ConstraintScope(cells=(2,)), status=ConstraintStatus.PROTECTIVE
    )
    s = mission(constraints=(hold,))
    reasons = failing(s, assign(s, "a", {"r1": line(0, 3)}))
    assert "protective hold" in reasons["res"] and "h2" in reasons["bd"]
    assert "cuts the corner" in failing(s, assign(s, "a", {"r1": (0, 11, 12, 3)}, length=9))["res"]
    assert failing(s, assign(s, "a", {"r1": (0, 11, 12, 13, 3)}, length=9)) == {}
    unknown = assign(s, "a", {"r1": (0, 11, 12, 13, 3)}, repair="rep-9")
    assert "unknown repair rep-9" in failing(s, unknown)["bd"]


def test_verify_never_raises_and_gives_one_verdict_per_proposal() -> None:
    s = mission()
    odd = Proposal(id="z", kind=ProposalKind.ASSIGN, source="?", version=-1, coalition=("ghost",))
    bad = [odd, replace(odd, claims=(TravelClaim(robot="ghost", path=(10**30,), energy=-1, ticks=-1, exec_energy=0),))]
    verdicts = verify_all(bad, s)
    assert [v.proposal for v in verdicts] == ["z", "z"]
    assert all(not v.ok and len(v.checks) == 6 for v in verdicts)


def test_a_shared_cache_changes_no_verdict() -> None:
    from governor.derive.cache import Derived

    s = mission()
    good = assign(s, "a", {"r1": line(0, 3)})
    cache = Derived()
    for p in (good, replace(good, version=-1), good):
        assert verify(p, s, cache=cache) == verify(p, s)
    assert cache.indexes and cache.maps


def test_a_repair_may_release_work_inside_its_scope_but_an_ordinary_proposal_may_not() -> None:
    from governor.events import RepairScoped

    s = commit(mission(), assign(mission(), "a", {"r1": line(0, 3)}))
    release = Proposal(
        id="rel", kind=ProposalKind.REPAIR, source="repairer", version=s.version, scope=("a",),
        delta_f=ForestDelta(changes=(NodeChange(node="a", trigger=Trigger.RELEASE),)),
    )
    assert "releases active commitment a outside a repair" in failing(s, release)["bd"]
    s = evolve(s, RepairScoped(repair="rep-1", epoch=0, disturbed=("a",), units=("T",), scope=("a", "e")))
    as_repair = replace(release, repair="rep-1", version=s.version)
    assert failing(s, as_repair) == {}
    after = commit(s, as_repair)
    assert after.forest.nodes["a"].state.value == "ready" and not after.board.locks and not after.board.robots["r1"].trace
    wide = replace(as_repair, delta_f=ForestDelta(changes=(
        NodeChange(node="a", trigger=Trigger.RELEASE), NodeChange(node="f", trigger=Trigger.FREEZE))))
    assert "touches f outside repair rep-1's scope" in failing(s, wide)["bd"]


def test_verified_hard_order_and_mutex_constraints_bind_the_interval() -> None:
    order = Constraint(id="o1", type="order", scope=ConstraintScope(nodes=("a", "f")),
                       status=ConstraintStatus.VERIFIED_HARD)
    mutex = Constraint(id="m1", type="mutex", scope=ConstraintScope(nodes=("d", "c")),
                       status=ConstraintStatus.VERIFIED_HARD)
    s = mission(constraints=(order, mutex))
    assert "order o1: f must start after a ends" in failing(s, assign(s, "f", {"r1": line(0, 65)}))["temp"]
    s2 = commit(s, assign(s, "a", {"r1": line(0, 3)}))
    assert failing(s2, assign(s2, "f", {"r1": line(3, 65)}, start=20, pid="p2")) == {}
    s3 = commit(s, assign(s, "c", {"r1": line(0, 7), "r2": line(9, 7)}, length=30))
    s3 = replace(s3, board=replace(s3.board, robots={
        **s3.board.robots, "r2": replace(s3.board.robots["r2"], caps=("lift",), trace=())}))
    clash = assign(s3, "d", {"r2": line(9, 2)}, length=12, pid="p3")
    assert "mutex m1: d overlaps c" in failing(s3, clash)["res"]


def test_inserted_branches_must_name_live_parents_and_stay_acyclic() -> None:
    s = mission()
    probe = NodeSpec(id="probe", parent="T", tree="T", preds=("probe2",))
    probe2 = NodeSpec(id="probe2", parent="T", tree="T", preds=("probe",))
    p = Proposal(id="ins", kind=ProposalKind.DIAGNOSE, source="x", version=s.version, scope=("T",),
                 delta_f=ForestDelta(insert=(probe, probe2)))
    assert "cycle" in failing(s, p)["dep"]
    dup = replace(p, delta_f=ForestDelta(insert=(replace(probe, preds=()), replace(probe, preds=()))))
    assert "repeats" in failing(s, dup)["dep"]
    under_task = replace(p, delta_f=ForestDelta(insert=(replace(probe, parent="a", preds=()),)), scope=("a",))
    assert "parent a is executable" in failing(s, under_task)["dep"]
    fine = replace(p, delta_f=ForestDelta(insert=(replace(probe, preds=("a",)),)))
    assert failing(s, fine) == {}
    assert "probe" in commit(s, fine).forest.nodes


def test_beliefs_that_are_not_numbers_never_make_a_claim_pass() -> None:
    s = mission()
    assert s.belief.world is not None
    bad = np.ones((H, W))
    bad[0, 2] = np.nan
    s = replace(s, belief=replace(s.belief, world=replace(s.belief.world, mu_e=grid_from_array(bad, 1.0))))
    p = assign(mission(), "a", {"r1": line(0, 3)})
    assert "not numbers" in failing(s, p)["eng"]
