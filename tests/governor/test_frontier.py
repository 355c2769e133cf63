"""Eq. (4), the executable frontier: which ready work may be committed now, on a small site and against a
brute-force oracle."""

from __future__ import annotations

import msgspec
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import synthetic
from governor.events import MissionDeclared, NodeTransitioned
from governor.fold.draft import Draft
from governor.fold.evolve import evolve, fold, initial_state
from governor.derive.frontier import frontier
from governor.model import (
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
from governor.state.state import Lock, RobotRecord, State, TaskRecord

replace = msgspec.structs.replace
ROBOT = RobotSpec(id="r0", caps=("lift",), power=1.0, capacity=100.0, reserve=10.0)


def _g(*resources: str) -> Attributes:
    return Attributes(x=0.0, y=0.0, caps=("lift",), work=5.0, resources=resources)


def _site() -> State:
    nodes = (
        NodeSpec(id="A", executable=False, contract=Contract(zones=("z9",))),
        NodeSpec(id="a1", parent="A", attrs=_g("ws0"), contract=Contract(zones=("z1",))),
        NodeSpec(id="a2", parent="A", attrs=_g("dock")),
        NodeSpec(id="B", executable=False, preds=("a1",)),
        NodeSpec(id="b1", parent="B", attrs=_g()),
        NodeSpec(id="c", attrs=_g("ws0")),
        NodeSpec(id="u"),  # not grounded
    )
    return evolve(
        initial_state(),
        MissionDeclared(
            mission="m",
            scenario="hand",
            seed=0,
            method="test",
            nodes=nodes,
            robots=(ROBOT,),
            resources=(ResourceSpec(id="ws0"), ResourceSpec(id="dock", shareable=True)),
        ),
    )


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


def _at(state: State, tick: int) -> State:
    return replace(state, clock=replace(state.clock, tick=tick))


def _hold(
    cid: str,
    status: ConstraintStatus = ConstraintStatus.PROTECTIVE,
    until: int | None = None,
    **scope: tuple[str, ...],
) -> Constraint:
    return Constraint(id=cid, type="keepout", scope=ConstraintScope(**scope), status=status, until=until)


def test_ready_grounded_work_with_completed_predecessors_is_the_frontier() -> None:
    s = _site()
    assert frontier(s) == ("a1", "a2", "c")  # b1 waits on its parent's predecessor a1, u is not grounded


def test_a_live_lock_by_another_node_keeps_work_off_until_its_interval_ends() -> None:
    s = _at(_site(), 10)
    locked = _with(s, locks={"ws0": (Lock(resource="ws0", node="a1", holders=("r0",), start=10, end=20),)})
    assert frontier(locked) == ("a1", "a2")  # c needs ws0; a1 holds it itself
    assert frontier(_at(locked, 20)) == ("a1", "a2", "c")
    future = _with(s, locks={"ws0": (Lock(resource="ws0", node="u", holders=("r0",), start=30, end=40),)})
    assert frontier(future) == ("a2",)  # a reservation later on still claims the resource


def test_a_shareable_resource_never_blocks() -> None:
    s = _with(_site(), locks={"dock": (Lock(resource="dock", node="c", holders=("r0",), start=0, end=99),)})
    assert "a2" in frontier(s)


def test_a_protective_hold_on_the_node_its_zone_its_resource_or_an_ancestor_keeps_it_off() -> None:
    s = _site()
    assert frontier(_with(s, constraints={"h": _hold("h", nodes=("a1",))})) == ("a2", "c")
    assert frontier(_with(s, constraints={"h": _hold("h", zones=("z1",))})) == ("a2", "c")
    assert frontier(_with(s, constraints={"h": _hold("h", resources=("ws0",))})) == ("a2",)
    assert frontier(_with(s, constraints={"h": _hold("h", nodes=("A",))})) == ("c",)
    assert frontier(_with(s, constraints={"h": _hold("h", zones=("z9",))})) == (
        "a1",
        "a2",
        "c",
    )  # ancestor zone


def test_expired_candidate_and_verified_constraints_hold_nothing() -> None:
    s = _at(_site(), 50)
    for c in (
        _hold("h", until=50, nodes=("a1",)),
        _hold("h", ConstraintStatus.CANDIDATE, nodes=("a1",)),
        _hold("h", ConstraintStatus.VERIFIED_HARD, nodes=("a1",)),
    ):
        assert frontier(_with(s, constraints={"h": c})) == ("a1", "a2", "c")


def test_a_frozen_or_blocked_ancestor_holds_its_subtree() -> None:
    s = _site()
    for st_ in (NodeState.FROZEN, NodeState.BLOCKED, NodeState.ABANDONED):
        halted = _with(s, nodes={"A": replace(s.forest.nodes["A"], state=st_)})  # children still marked ready
        assert frontier(halted) == ("c",)
    frozen = evolve(s, NodeTransitioned(node="A", trigger=Trigger.FREEZE, tick=0))
    assert frontier(frozen) == ("c",)


def test_committed_work_leaves_the_frontier_and_completion_opens_its_successors() -> None:
    s = _site()
    done = _with(s, nodes={"a1": replace(s.forest.nodes["a1"], state=NodeState.COMPLETED)})
    assert "a1" not in frontier(done) and "b1" not in frontier(done)  # b1 is still open in χ
    marked = _with(done, nodes={"b1": replace(done.forest.nodes["b1"], state=NodeState.READY)})
    assert "b1" in frontier(marked)
    early = _with(s, nodes={"b1": replace(s.forest.nodes["b1"], state=NodeState.READY)})
    assert "b1" not in frontier(early)  # marked ready but its ancestor's predecessor is not done


# -- brute force ------------------------------------------------------------------------------------------------


def oracle(s: State) -> tuple[str, ...]:
    """Eq. (4) written out literally, one node at a time."""
    holds = [
        c
        for c in s.board.constraints.values()
        if c.status is ConstraintStatus.PROTECTIVE and (c.until is None or c.until > s.clock.tick)
    ]
    out = []
    for v in s.forest.nodes.values():
        if not v.executable or v.attrs is None or v.state is not NodeState.READY:
            continue
        chain = [v]
        while chain[-1].parent is not None:
            chain.append(s.forest.nodes[chain[-1].parent])
        if any(s.forest.nodes[p].state is not NodeState.COMPLETED for n in chain for p in n.preds):
            continue
        if any(a.state in (NodeState.BLOCKED, NodeState.FROZEN, NodeState.ABANDONED) for a in chain[1:]):
            continue
        if any(n.id in c.scope.nodes for c in holds for n in chain):
            continue
        if any(
            set(c.scope.zones) & set(v.contract.zones) or set(c.scope.resources) & set(v.attrs.resources)
            for c in holds
        ):
            continue
        taken = False
        for r in v.attrs.resources:
            spec = s.board.resources.get(r)
            if spec is not None and spec.shareable:
                continue
            taken = taken or any(
                lk.node != v.id and (lk.end > s.clock.tick or s.forest.nodes[lk.node].state in (NodeState.COMMITTED, NodeState.RUNNING))
                for lk in s.board.locks.get(r, ())
            )
        if not taken:
            out.append(v.id)
    return tuple(sorted(out))


def perturbed(seed: int, steps: int) -> State:
    """A driven synthetic mission, then shaken: halted composites, composite preds, zones, holds, locks, readiness."""
    s = evolve(initial_state(), synthetic.declaration(nodes=40, robots=3, trees=4, seed=seed % 97))
    s = fold(s, synthetic.drive(s, seed=seed, max_events=steps))
    rng = np.random.default_rng(seed)
    d = Draft(s)
    ids = sorted(s.forest.nodes)
    execs = [n for n in ids if s.forest.nodes[n].executable]
    comps = [n for n in ids if not s.forest.nodes[n].executable]
    nodes = d.forest.nodes()
    for n in execs:
        node = nodes[n]
        if rng.random() < 0.3:
            node = replace(node, contract=replace(node.contract, zones=(f"z{int(rng.integers(3))}",)))
        if node.state is NodeState.OPEN and rng.random() < 0.3:
            node = replace(node, state=NodeState.READY)
        nodes[n] = node
    for c in comps:
        r = rng.random()
        if r < 0.15:
            nodes[c] = replace(
                nodes[c],
                state=(NodeState.BLOCKED, NodeState.FROZEN, NodeState.ABANDONED)[int(rng.integers(3))],
            )
        elif r < 0.3:
            nodes[c] = replace(nodes[c], preds=(execs[int(rng.integers(len(execs)))],))
    cons = d.board.constraints()
    for k in range(int(rng.integers(0, 5))):
        cons[f"h{k}"] = Constraint(
            id=f"h{k}",
            type="keepout",
            status=list(ConstraintStatus)[int(rng.integers(6))],
            until=None if rng.random() < 0.5 else int(rng.integers(0, 400)),
            scope=ConstraintScope(
                nodes=(ids[int(rng.integers(len(ids)))],) if rng.random() < 0.6 else (),
                zones=("z0",) if rng.random() < 0.3 else (),
                resources=("ws1",) if rng.random() < 0.3 else (),
            ),
        )
    locks = d.board.locks()
    for _ in range(int(rng.integers(0, 4))):
        r = f"ws{int(rng.integers(4))}"
        start = int(rng.integers(0, 300))
        locks[r] = locks.get(r, ()) + (
            Lock(
                resource=r,
                node=execs[int(rng.integers(len(execs)))],
                holders=("r00",),
                start=start,
                end=start + int(rng.integers(1, 60)),
            ),
        )
    d.state.clock = replace(d.state.clock, tick=int(rng.integers(0, 400)))
    return d.freeze()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 300))
def test_frontier_equals_the_brute_force_oracle(seed: int, steps: int) -> None:
    s = perturbed(seed, steps)
    assert frontier(s) == oracle(s)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 400))
def test_frontier_on_an_unperturbed_drive_is_the_ready_work_drive_could_assign(seed: int, steps: int) -> None:
    s = evolve(initial_state(), synthetic.declaration(nodes=30, robots=3, seed=seed % 50))
    s = fold(s, synthetic.drive(s, seed=seed, max_events=steps))
    ready = {n.id for n in s.forest.nodes.values() if n.state is NodeState.READY}
    assert set(frontier(s)) <= ready and frontier(s) == oracle(s)
