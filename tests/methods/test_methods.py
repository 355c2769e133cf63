"""The evaluation's methods as configurations: every registered method runs a whole mission, ours and the noisy
agent stay clean, the noisy agent's mistakes are caught by the predicate each one aims at, the coarse baseline gate
checks exactly its six coarse things (and lets a temporal-anchor violation through that Ω stops), and the LiP-LP
allocation is the optimum of its assignment program."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path
from typing import Any

import msgspec
import pytest

from forestboard.app.methods import METHODS
from forestboard.app.session import RunResult, run_mission
from governor.gates.coarse import NOT_CHECKED, coarse_gate
from governor.events import (
    Committed,
    ConstraintAdmitted,
    EpochStarted,
    MissionDeclared,
    MissionEnded,
    ProposalReceived,
    RepairScoped,
    VerificationRecorded,
)
from governor.fold.evolve import fold, initial_state
from governor.derive.frontier import frontier
from governor.fold.ledger_fold import decode_envelope
from governor.model import Anchor, Constraint, ConstraintScope, ConstraintStatus, NodeState
from governor.proposals import LockGrant, Proposal, TaskUpdate, TravelClaim
from governor.state.state import State
from governor.verify import verify
from ledger import MCAPStore
from peers.sources.allocators import DartDag, Greedy, LipLp, available, lp_assign, teams
from peers.convert import declare
from peers.sources.noisy import EXPECTED_PREDICATE, NoisyAgent
from sim2d import generate

_RUNS: dict[str, RunResult] = {}


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("missions")


def mission(name: str, where: Path) -> RunResult:
    """The factory seed-42 mission of method `name` (run once per test module)."""
    if name not in _RUNS:
        _RUNS[name] = run_mission("factory", 42, name, peers="inproc", ledger=where / f"factory-42-{name}.mcap")
    return _RUNS[name]


def events_of(result: RunResult) -> list[Any]:
    with MCAPStore.open(result.ledger, "r") as store:
        return [decode_envelope(env) for env in store.read()]


# -- whole missions ----------------------------------------------------------------------------------------------


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_runs_a_factory_mission_to_its_end(name: str, runs_dir: Path) -> None:
    result = mission(name, runs_dir)
    ended = [e for e in events_of(result) if isinstance(e, MissionEnded)]
    assert len(ended) == 1
    assert result.metrics.valid
    assert result.events == result.version > 0


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["dart-dag", "lip-lp", "greedy", "random"])
def test_baselines_hear_no_robot_bids_only_their_allocator_and_the_governor(name: str, runs_dir: Path) -> None:
    sources = {e.proposal.source for e in events_of(mission(name, runs_dir)) if isinstance(e, ProposalReceived)}
    assert sources <= {name, "governor"} and name in sources


@pytest.mark.timeout(120)
def test_no_risk_cost_declares_beta_zero_for_every_planner_and_the_verifier(runs_dir: Path) -> None:
    decl = next(e for e in events_of(mission("no-risk-cost", runs_dir)) if isinstance(e, MissionDeclared))
    assert decl.params.beta == 0.0
    assert METHODS["ours"].beta == 1.0


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", ["ours", "noisy-agent"])
def test_ours_and_the_noisy_agent_keep_a_clean_record(name: str, runs_dir: Path) -> None:
    m = mission(name, runs_dir).metrics
    assert (m.invalid, m.lock_violations, m.duplicates, m.abandoned, m.disruption_events) == (0, 0, 0, 0, 0)
    assert m.raw_completion == 1.0


@pytest.mark.timeout(120)
def test_flat_bb_writes_second_assignments_of_active_work_and_the_auditor_counts_them(runs_dir: Path) -> None:
    events = events_of(mission("flat-bb", runs_dir))
    decl = next(e for e in events if isinstance(e, MissionDeclared))
    assert decl.blackboard == "flat"
    ours = next(e for e in events_of(mission("ours", runs_dir)) if isinstance(e, MissionDeclared))
    assert ours.blackboard is msgspec.UNSET
    state, again = fold(initial_state(), [decl]), 0
    for e in events[1:]:
        if isinstance(e, Committed):
            again += sum(1 for ch in e.delta_f.changes if ch.trigger.value == "commit"
                         and state.forest.nodes[ch.node].state in (NodeState.COMMITTED, NodeState.RUNNING))
        state = fold(state, [e])
    m = mission("flat-bb", runs_dir).metrics
    assert again > 0 and m.duplicates == again  # every written second assignment, and nothing else
    assert sum(kinds.count("duplicate") for kinds in m.per_node.values()) == again
    assert not any(isinstance(e, (ProposalReceived, VerificationRecorded)) for e in events)  # a flat board


@pytest.mark.timeout(120)
def test_each_kind_of_noisy_mistake_is_rejected_by_the_predicate_it_offends(runs_dir: Path) -> None:
    result = mission("noisy-agent", runs_dir)
    caught: Counter[tuple[str, str]] = Counter()
    committed: Counter[str] = Counter()
    for e in events_of(result):
        if isinstance(e, VerificationRecorded) and e.source == "noisy":
            kind = e.verdict.proposal.split("-")[3]
            if kind in EXPECTED_PREDICATE:
                assert not e.verdict.ok, e.verdict
                assert EXPECTED_PREDICATE[kind] in e.verdict.failed(), e.verdict
                caught[(kind, EXPECTED_PREDICATE[kind])] += 1
        elif isinstance(e, Committed) and e.source == "noisy":
            committed[e.proposal.split("-")[3]] += 1
    for kind in ("cap", "eng", "lock", "scope"):  # the factory has no protective holds to relax (tested below)
        assert caught[(kind, EXPECTED_PREDICATE[kind])] > 0, caught
    assert set(committed) <= {"ok"}, committed
    assert committed["ok"] > 0
    rej = result.metrics.rejections
    assert all(rej.get(p, 0) > 0 for p in ("cap", "eng", "res", "bd"))


def test_relaxing_a_protective_hold_is_rejected_by_the_boundary_predicate() -> None:
    s = declared("factory")
    hold = Constraint(id="hz-hold", type="keepout", scope=ConstraintScope(nodes=(frontier(s)[0],)),
                      guard="while-unresolved", check="hazard-at-site", source="r01",
                      status=ConstraintStatus.PROTECTIVE, safety_critical=True)
    s = fold(s, [ConstraintAdmitted(constraint=hold)])
    agent = NoisyAgent(7, share=1.0)
    relax = [p for _ in range(10) for p in agent.propose(s, ()) if "-relax-" in p.id]
    assert relax
    for p in relax:
        assert verify(p, s).failed() == ("bd",)


def test_the_noisy_agent_is_reproducible_from_the_seed() -> None:
    s = declared("factory")
    a, b = NoisyAgent(3), NoisyAgent(3)
    assert [p.id for p in a.propose(s, frontier(s))] == [p.id for p in b.propose(s, frontier(s))]


# -- the coarse gate ---------------------------------------------------------------------------------------------


def declared(scenario: str) -> State:
    decl = declare(generate(scenario, 42), "test")
    return fold(initial_state(), [decl, EpochStarted(epoch=1, tick=0, frontier=())])


def honest(s: State, nid: str | None = None) -> Proposal:
    """An allocator's proposal for a frontier node (DART-DAG's choice)."""
    props = DartDag().propose(s, frontier(s))
    return props[0] if nid is None else next(p for p in props if p.delta_b.tasks[0].node == nid)


def node_of(p: Proposal) -> str:
    return p.delta_b.tasks[0].node


def failing(p: Proposal, s: State) -> dict[str, str]:
    return {c.predicate: c.reason for c in coarse_gate(p, s).checks if not c.ok}


def test_the_coarse_gate_passes_an_allocator_proposal_and_leaves_temp_and_bd_unchecked() -> None:
    s = declared("factory")
    v = coarse_gate(honest(s), s)
    assert v.ok
    assert [c.predicate for c in v.checks] == ["dep", "cap", "eng", "temp", "res", "bd"]
    assert {c.predicate: c.reason for c in v.checks}["temp"] == NOT_CHECKED
    assert {c.predicate: c.reason for c in v.checks}["bd"] == NOT_CHECKED


def test_the_coarse_gate_rejects_a_robot_without_the_capability() -> None:
    s = declared("factory")
    p = honest(s)
    need = set(s.forest.nodes[node_of(p)].attrs.caps)  # type: ignore[union-attr]
    wrong = next(r for r in sorted(s.board.robots) if not need <= set(s.board.robots[r].caps))
    bad = msgspec.structs.replace(p, coalition=(wrong,), delta_b=msgspec.structs.replace(
        p.delta_b, tasks=(msgspec.structs.replace(p.delta_b.tasks[0], owner=(wrong,)),)),
        claims=(msgspec.structs.replace(p.claims[0], robot=wrong),))
    assert "capability" in failing(bad, s)["cap"]


def test_the_coarse_gate_takes_the_energy_claim_at_face_value() -> None:
    s = declared("factory")
    p = honest(s)
    rid = p.coalition[0]
    have = s.board.robots[rid].energy - s.board.robots[rid].reserve
    greedy = msgspec.structs.replace(p, claims=(msgspec.structs.replace(p.claims[0], energy=have + 1.0),))
    assert set(failing(greedy, s)) == {"eng"}
    cheap = msgspec.structs.replace(p, claims=(msgspec.structs.replace(p.claims[0], energy=0.0),))
    assert coarse_gate(cheap, s).ok  # an optimistic claim passes the coarse gate
    assert "eng" in verify(cheap, s).failed()  # ... and not Ω


def test_the_coarse_gate_rejects_a_known_blocked_cell_on_the_path() -> None:
    s = declared("factory")
    p = honest(s)
    cell = min(s.belief.blocked)
    claim: TravelClaim = msgspec.structs.replace(p.claims[0], path=p.claims[0].path + (cell,))
    assert set(failing(msgspec.structs.replace(p, claims=(claim,)), s)) == {"res"}
    assert "passability" in failing(msgspec.structs.replace(p, claims=(claim,)), s)["res"]


def test_the_coarse_gate_rejects_work_whose_predecessors_are_not_done() -> None:
    s = declared("factory")
    p = honest(s)
    waiting = next(n.id for n in sorted(s.forest.nodes.values(), key=lambda n: n.id)
                   if n.executable and n.attrs is not None and n.state is NodeState.OPEN and n.preds)
    moved = msgspec.structs.replace(p, delta_f=msgspec.structs.replace(p.delta_f, changes=(
        msgspec.structs.replace(p.delta_f.changes[0], node=waiting),)))
    assert "dependency" in failing(moved, s)["dep"]


def commit(s: State, p: Proposal) -> State:
    return fold(s, [Committed(epoch=s.clock.epoch, proposal=p.id, proposal_kind=p.kind, source=p.source,
                              coalition=p.coalition, delta_f=p.delta_f, delta_b=p.delta_b, cost=p.cost, tick=s.clock.tick)])


def reserving(p: Proposal, resource: str) -> Proposal:
    """`p` also reserving and locking `resource` over its interval."""
    task: TaskUpdate = p.delta_b.tasks[0]
    grant = LockGrant(resource=resource, node=task.node, holders=p.coalition, start=task.start or 0,
                      end=task.end or 1)
    return msgspec.structs.replace(p, delta_b=msgspec.structs.replace(
        p.delta_b, tasks=(msgspec.structs.replace(task, reservation=task.reservation + (resource,)),),
        locks_add=p.delta_b.locks_add + (grant,)))


def test_the_coarse_gate_rejects_a_duplicate_and_an_overlapping_lock() -> None:
    s = declared("factory")
    first, second = LipLp().propose(s, frontier(s))[:2]
    resource = sorted(s.board.resources)[0]
    locked = reserving(first, resource)
    assert coarse_gate(locked, s).ok
    s2 = commit(s, locked)
    again = msgspec.structs.replace(locked, id="again")
    assert "duplicate" in failing(again, s2)["dep"]
    assert coarse_gate(second, s2).ok
    held = s2.board.locks[resource][0]
    task = second.delta_b.tasks[0]
    if task.end <= held.start or held.end <= task.start:  # type: ignore[operator]
        assert coarse_gate(reserving(second, resource), s2).ok  # same resource, disjoint intervals
    overlapping = msgspec.structs.replace(second, delta_b=msgspec.structs.replace(second.delta_b, tasks=(
        msgspec.structs.replace(task, start=held.start, end=held.end),)))
    assert "lock" in failing(reserving(overlapping, resource), s2)["res"]


def test_a_temporal_anchor_violation_passes_the_coarse_gate_but_not_omega() -> None:
    s = declared("factory")
    p = honest(s)
    # the allocator plans through ground nobody has sensed; make it known so only the anchor is wrong
    s = msgspec.structs.replace(s, belief=msgspec.structs.replace(s.belief, sensed={c: "test" for claim in p.claims for c in claim.path}))
    nid = node_of(p)
    node = s.forest.nodes[nid]
    anchored = msgspec.structs.replace(node, contract=msgspec.structs.replace(node.contract,
                                                                               anchor=Anchor(earliest=10_000)))
    s = msgspec.structs.replace(s, forest=msgspec.structs.replace(s.forest, nodes={**s.forest.nodes, nid: anchored}))
    assert verify(p, s).failed() == ("temp",)
    assert coarse_gate(p, s).ok


# -- allocators --------------------------------------------------------------------------------------------------


def brute_force(pairs: list[tuple[str, tuple[str, ...], float]]) -> tuple[int, float]:
    """(most nodes allocated, least total cost among those) over every feasible subset."""
    best = (0, 0.0)
    for k in range(1, len(pairs) + 1):
        for combo in itertools.combinations(range(len(pairs)), k):
            nodes = [pairs[j][0] for j in combo]
            robots = [r for j in combo for r in pairs[j][1]]
            if len(set(nodes)) < len(nodes) or len(set(robots)) < len(robots):
                continue
            cost = sum(pairs[j][2] for j in combo)
            if k > best[0] or (k == best[0] and cost < best[1]):
                best = (k, cost)
    return best


def test_the_lip_lp_allocation_is_the_optimum_of_its_assignment_program() -> None:
    pairs = [("a", ("r1",), 4.0), ("a", ("r2",), 1.0), ("b", ("r2",), 2.0), ("b", ("r3",), 9.0),
             ("c", ("r1",), 3.0), ("c", ("r1", "r3"), 0.5), ("d", ("r3",), 5.0), ("d", ("r2",), 0.1)]
    chosen = lp_assign(pairs)
    got = (len(chosen), sum(pairs[j][2] for j in chosen))
    assert got[0] == brute_force(pairs)[0]
    assert got[1] == pytest.approx(brute_force(pairs)[1])
    assert len({pairs[j][0] for j in chosen}) == len(chosen)


def test_allocators_give_each_available_robot_at_most_one_task() -> None:
    s = declared("factory")
    for alloc in (DartDag(), LipLp(), Greedy()):
        props = alloc.propose(s, frontier(s))
        robots = [r for p in props for r in p.coalition]
        assert props and len(robots) == len(set(robots)) and set(robots) <= set(available(s))
        for p in props:
            assert p.coalition in teams(s, node_of(p), available(s))


@pytest.mark.timeout(120)
def test_global_repair_scopes_everything_and_its_replanner_only_commits_as_repair(tmp_path: Path) -> None:
    result = run_mission("medium", 42, "global-repair", peers="inproc", ledger=tmp_path / "medium-global.mcap")
    events = events_of(result)
    scopes = [e for e in events if isinstance(e, RepairScoped)]
    assert scopes, "medium seed 42 has disturbances"
    for rs in scopes:
        assert len(rs.scope) > len(rs.disturbed)  # global: far more than the disturbed nodes' closure
    moved = [e for e in events if isinstance(e, Committed) and e.source == "replanner"]
    assert all(e.repair is not None for e in moved)
