"""Bounded repair scoping (Eq. 12) and Proposition 2: a repair confined to F^aff leaves the rest byte-identical."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import synthetic
from governor.derive.ect import HARD_TYPES, derive_ect
from governor.errors import NotApplicable
from governor.events import MissionDeclared, NodeTransitioned
from governor.fold.draft import Draft
from governor.fold.forest_delta import insert
from governor.fold.evolve import evolve, fold, initial_state
from governor.model import (
    Anchor,
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    Node,
    NodeSpec,
    NodeState,
    ResourceSpec,
    RobotSpec,
    Trigger,
)
from governor.proposals import TraceEntry
from governor.derive.scope import RepairScope, affected_scope, global_scope, in_scope, outside_scope_bytes, project
from governor.state.state import Lock, RobotRecord, State, TaskRecord

replace = msgspec.structs.replace
ROBOTS = (
    RobotSpec(id="r0", caps=("lift",), power=1.0, capacity=100.0, reserve=10.0),
    RobotSpec(id="r1", caps=("lift",), power=1.0, capacity=100.0, reserve=10.0),
)


def _g(*resources: str) -> Attributes:
    return Attributes(x=0.0, y=0.0, caps=("lift",), work=5.0, resources=resources)


# P: p1 -> p2        Q: q1 (ws0) -> q2 (makes kit)        R: r1 (ws0), r2 (needs kit, anchored)
# S: s1 (after q2), s2, both ungrounded: one quiet unit
def _yard() -> State:
    nodes = (
        NodeSpec(id="P", executable=False),
        NodeSpec(id="p1", parent="P", attrs=_g("ws1")),
        NodeSpec(id="p2", parent="P", preds=("p1",), attrs=_g()),
        NodeSpec(id="Q", executable=False),
        NodeSpec(id="q1", parent="Q", attrs=_g("ws0")),
        NodeSpec(id="q2", parent="Q", preds=("q1",), attrs=_g(), contract=Contract(outputs=("kit",))),
        NodeSpec(id="R", executable=False),
        NodeSpec(id="r1", parent="R", attrs=_g("ws0")),
        NodeSpec(
            id="r2",
            parent="R",
            attrs=_g(),
            contract=Contract(preconditions=("kit",), anchor=Anchor(earliest=5), safety_critical=True),
        ),
        NodeSpec(id="S", executable=False),
        NodeSpec(id="s1", parent="S", preds=("q2",)),
        NodeSpec(id="s2", parent="S"),
    )
    s = evolve(
        initial_state(),
        MissionDeclared(
            mission="m",
            scenario="hand",
            seed=0,
            method="test",
            nodes=nodes,
            robots=ROBOTS,
            resources=(ResourceSpec(id="ws0"), ResourceSpec(id="ws1")),
            constraints=(
                Constraint(
                    id="h1",
                    type="keepout",
                    scope=ConstraintScope(cells=(3,)),
                    status=ConstraintStatus.PROTECTIVE,
                ),
            ),
        ),
    )
    d = Draft(s)  # p1 is committed to r0 and holds ws1
    d.forest.nodes()["p1"] = replace(s.forest.nodes["p1"], state=NodeState.COMMITTED)
    d.board.tasks()["p1"] = TaskRecord(node="p1", owner=("r0",), start=0, end=10)
    d.board.locks()["ws1"] = (Lock(resource="ws1", node="p1", holders=("r0",), start=0, end=10),)
    d.board.robots()["r0"] = replace(s.board.robots["r0"], trace=(TraceEntry(node="p1", start=0, end=10, energy=1.0),))
    return d.freeze()


def test_a_disturbance_with_no_hard_coupling_stays_in_its_own_unit() -> None:
    s = _yard()
    sc = affected_scope(s, derive_ect(s), ["p2"])
    assert sc.units == ("p2",) and sc.scope == ("p2",)
    assert "anchor:p1" in sc.boundary and "commit:p1" in sc.boundary and "lock:ws1/p1" in sc.boundary
    assert "unit:p1" in sc.boundary and "hold:h1" in sc.boundary


def test_a_global_repair_scope_is_every_unfinished_node_and_keeps_no_boundary() -> None:
    s = _yard()
    d = Draft(s)
    d.forest.nodes()["q1"] = replace(s.forest.nodes["q1"], state=NodeState.COMPLETED)
    s = d.freeze()
    sc = global_scope(s, derive_ect(s), ["p2", "p2"])
    assert isinstance(sc, RepairScope) and sc.version == s.version and sc.disturbed == ("p2",)
    assert "q1" not in sc.scope and sc.scope == tuple(sorted(set(s.forest.nodes) - {"q1"}))
    assert sc.units == sc.scope and sc.boundary == ()


def test_hard_coupling_pulls_in_mutex_partners_and_downstream_units_but_not_soft_or_upstream() -> None:
    s = _yard()
    soft = Constraint(
        id="k1",
        type="preference",
        scope=ConstraintScope(nodes=("q1", "p2")),
        status=ConstraintStatus.VERIFIED_SOFT,
    )
    s = _with(s, constraints={"k1": soft})
    sc = affected_scope(s, derive_ect(s), ["q1"])
    assert sc.units == ("S", "q1", "q2", "r1", "r2")  # ws0 mutex, pred q1->q2, kit flow, pred q2->s1
    assert sc.scope == ("S", "q1", "q2", "r1", "r2", "s1", "s2")
    assert {"anchor:r2", "safety:r2", "commit:p1", "lock:ws1/p1", "hold:h1"} <= set(sc.boundary)
    assert not any(b.endswith(":p2") for b in sc.boundary)
    upstream = affected_scope(s, derive_ect(s), ["r2"])
    assert upstream.units == ("r2",) and "unit:q2" in upstream.boundary  # the producer is boundary, not scope


def test_a_disturbed_branch_reaches_every_unit_below_it() -> None:
    s = _yard()
    sc = affected_scope(s, derive_ect(s), ["P"])
    assert sc.disturbed_units == ("p1", "p2") and sc.scope == ("P", "p1", "p2")
    assert "commit:p1" not in sc.boundary and "lock:ws1/p1" not in sc.boundary


def test_done_predecessors_are_boundary_and_downstream_work_is_absorbed() -> None:
    s = _yard()
    d = Draft(s)
    d.forest.nodes()["q1"] = replace(s.forest.nodes["q1"], state=NodeState.COMPLETED)
    s = d.freeze()
    sc = affected_scope(s, derive_ect(s), ["q2"])
    assert "done:q1" in sc.boundary and {"S", "r2"} <= set(sc.units)  # successors and consumers are in scope
    assert not any(b.startswith("down:") for b in sc.boundary)


def test_a_branch_waiting_on_the_scope_is_a_downstream_interface() -> None:
    s = _yard()
    d = Draft(s)  # branch R waits on p2, and its r1 is blocked, so R is opened (spine), not a unit
    d.forest.nodes()["R"] = replace(s.forest.nodes["R"], preds=("p2",))
    d.forest.nodes()["r1"] = replace(s.forest.nodes["r1"], state=NodeState.BLOCKED)
    s = d.freeze()
    ect = derive_ect(s)
    assert "R" in ect.spine
    sc = affected_scope(s, ect, ["p2"])
    assert {"r1", "r2"} <= set(sc.units) and "R" not in sc.scope and "down:R" in sc.boundary


def test_a_stale_ect_or_an_unknown_node_is_refused() -> None:
    s = _yard()
    ect = derive_ect(s)
    with pytest.raises(NotApplicable):
        affected_scope(s, ect, ["nowhere"])
    with pytest.raises(NotApplicable):
        affected_scope(replace(s, version=s.version + 1), ect, ["p2"])


def test_the_projection_holds_the_scope_its_robots_locks_and_constraints() -> None:
    s = _yard()
    sc = affected_scope(s, derive_ect(s), ["P"])
    b = project(s, sc)
    assert set(b.nodes) == {"P", "p1", "p2"} and set(b.tasks) == {"p1", "p2"}
    assert set(b.robots) == {"r0"} and [lk.node for lk in b.locks] == ["p1"]
    assert b.constraints == {}


def test_a_failed_commitment_inside_the_scope_leaves_the_outside_byte_identical() -> None:
    s = _yard()
    sc = affected_scope(s, derive_ect(s), ["p1"])
    failed = evolve(s, NodeTransitioned(node="p1", trigger=Trigger.FAIL, tick=3, robot="r0"))
    retried = evolve(failed, NodeTransitioned(node="p1", trigger=Trigger.RETRY, tick=3))
    assert outside_scope_bytes(retried, sc) == outside_scope_bytes(s, sc)
    assert not retried.board.locks and not retried.board.robots["r0"].trace


# -- Proposition 2 over random missions -------------------------------------------------------------------------


def _with(state: State, nodes: dict[str, Node] | None = None, tasks: dict[str, TaskRecord] | None = None,
          locks: dict[str, tuple[Lock, ...]] | None = None, robots: dict[str, RobotRecord] | None = None,
          constraints: dict[str, Constraint] | None = None) -> State:
    d = Draft(state)
    d.forest.nodes().update(nodes or {})
    d.board.tasks().update(tasks or {})
    d.board.locks().update(locks or {})
    d.board.robots().update(robots or {})
    d.board.constraints().update(constraints or {})
    return d.freeze()


def rich_state(seed: int, steps: int) -> State:
    """A driven synthetic mission with nested branches, zones, tokens and constraints of every status."""
    s = evolve(initial_state(), synthetic.declaration(nodes=36, robots=3, trees=4, seed=seed % 97))
    s = fold(s, synthetic.drive(s, seed=seed, max_events=steps))
    rng = np.random.default_rng(seed)
    d = Draft(s)
    nested = [NodeSpec(id="K", parent="T0", executable=False)]
    nested += [NodeSpec(id=f"k{i}", parent="K", attrs=_g() if rng.random() < 0.5 else None) for i in range(3)]
    insert(d, nested, "test")
    nodes = d.forest.nodes()
    for v in sorted(nodes):
        node = nodes[v]
        if node.executable and rng.random() < 0.4:
            toks = ("t0", "t1")
            nodes[v] = replace(
                node,
                contract=Contract(
                    outputs=(toks[int(rng.integers(2))],) if rng.random() < 0.3 else (),
                    preconditions=(toks[int(rng.integers(2))],) if rng.random() < 0.2 else (),
                    zones=(f"z{int(rng.integers(3))}",) if rng.random() < 0.3 else (),
                    safety_critical=bool(rng.random() < 0.1),
                ),
            )
    ids = sorted(nodes)
    cons = d.board.constraints()
    for k in range(int(rng.integers(0, 6))):
        cons[f"c{k}"] = Constraint(
            id=f"c{k}",
            type=("sync", "mutex", "spatial", "order", "preference", "keepout")[int(rng.integers(6))],
            status=list(ConstraintStatus)[int(rng.integers(6))],
            scope=ConstraintScope(
                nodes=tuple(ids[int(i)] for i in rng.integers(len(ids), size=int(rng.integers(1, 3))))
            ),
            safety_critical=bool(rng.random() < 0.2),
        )
    return d.freeze()


def _rewrite_scope(state: State, scope_nodes: frozenset[str], rng: np.random.Generator) -> State:
    """Arbitrary changes to scope records only: nodes, tasks, locks, trace entries, weak constraints, a new child."""
    d = Draft(state)
    nodes, tasks = d.forest.nodes(), d.board.tasks()
    states = list(NodeState)
    for v in sorted(scope_nodes):
        node = nodes[v]
        nodes[v] = replace(
            node,
            state=states[int(rng.integers(len(states)))],
            preds=(),
            contract=Contract(summary="rewritten by repair"),
        )
        if v in tasks:
            tasks[v] = replace(tasks[v], owner=("r00",), start=1, end=2, diagnostics=("repaired",))
    locks = d.board.locks()
    for r in list(locks):
        kept = tuple(lk for lk in locks[r] if lk.node not in scope_nodes)
        if kept:
            locks[r] = kept
        else:
            del locks[r]
    some = sorted(scope_nodes)[int(rng.integers(len(scope_nodes)))]
    locks["ws0"] = locks.get("ws0", ()) + (Lock(resource="ws0", node=some, holders=("r01",), start=5, end=9),)
    robots = d.board.robots()
    for rid in sorted(robots):
        trace = tuple(e for e in robots[rid].trace if e.node not in scope_nodes)
        if rng.random() < 0.5:
            trace += (TraceEntry(node=some, start=7, end=8, energy=2.0),)
        robots[rid] = replace(robots[rid], trace=trace)
    cons = d.board.constraints()
    for cid, c in sorted(cons.items()):
        if (
            c.status is not ConstraintStatus.PROTECTIVE
            and not c.safety_critical
            and c.scope.nodes
            and set(c.scope.nodes) <= scope_nodes
        ):
            cons[cid] = replace(c, status=ConstraintStatus.EXPIRED)
    cons["new"] = Constraint(
        id="new", type="order", scope=ConstraintScope(nodes=(some,)), status=ConstraintStatus.VERIFIED_HARD
    )
    parents = sorted(v for v in scope_nodes if not nodes[v].executable)
    if parents:
        p = parents[0]
        nodes["repair-probe"] = Node(
            id="repair-probe",
            parent=p,
            tree="",
            executable=True,
            preds=(),
            contract=Contract(),
            attrs=None,
            expandable=False,
            state=NodeState.OPEN,
        )
        nodes[p] = replace(nodes[p], children=nodes[p].children + ("repair-probe",))
        tasks["repair-probe"] = TaskRecord(node="repair-probe")
    return d.freeze()


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 300), data=st.data())
def test_proposition_2_a_change_confined_to_the_scope_leaves_the_outside_byte_identical(
    seed: int, steps: int, data: st.DataObject
) -> None:
    s = rich_state(seed, steps)
    ect = derive_ect(s)
    disturbed = data.draw(st.lists(st.sampled_from(sorted(s.forest.nodes)), min_size=1, max_size=3))
    sc = affected_scope(s, ect, disturbed)
    assert set(disturbed) <= set(sc.scope)
    assert all(e.b in sc.units for e in ect.edges if e.type in HARD_TYPES and e.a in sc.units)
    before = outside_scope_bytes(s, sc)
    rng = np.random.default_rng(seed)
    repaired = _rewrite_scope(s, in_scope(s, sc), rng)
    assert outside_scope_bytes(repaired, sc) == before

    outside = sorted(set(s.forest.nodes) - in_scope(s, sc))
    if outside:  # the check can fail: one record outside the scope changes, and so do the bytes
        v = outside[int(rng.integers(len(outside)))]
        touched = _with(repaired, nodes={v: replace(s.forest.nodes[v], contract=Contract(summary="touched"))})
        assert outside_scope_bytes(touched, sc) != before


def test_any_kind_of_outside_record_changes_the_bytes() -> None:
    s = _yard()
    sc = affected_scope(s, derive_ect(s), ["q1"])
    before = outside_scope_bytes(s, sc)
    r0 = s.board.robots["r0"]
    for changed in (
        _with(s, tasks={"p1": replace(s.board.tasks["p1"], end=11)}),
        _with(s, locks={"ws1": (replace(s.board.locks["ws1"][0], end=12),)}),
        _with(s, robots={"r0": replace(r0, trace=())}),
        _with(s, constraints={"h1": replace(s.board.constraints["h1"], status=ConstraintStatus.EXPIRED)}),
        _with(
            s, constraints={"c": Constraint(id="c", type="sync", scope=ConstraintScope(nodes=("q1", "p2")))}
        ),
    ):
        assert outside_scope_bytes(changed, sc) != before
