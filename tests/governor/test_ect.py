"""The derived execution coupling topology, told on a hand-built forest and checked against networkx oracles."""

from __future__ import annotations

from typing import Any

import msgspec
import networkx as nx
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import synthetic
from governor.codec import canonical
from governor.derive.ect import ECT, EDGE_TYPES, EXPOSED, HARD_TYPES, derive_ect, ect_summary, hard_closure
from governor.events import MissionDeclared
from governor.fold.evolve import evolve, fold, initial_state
from governor.model import (
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    NodeState,
    ResourceSpec,
    RobotSpec,
)
from governor.state.state import State

CS = ConstraintStatus
ROBOTS = tuple(
    RobotSpec(
        id=f"r{k}",
        caps=(synthetic.CAPS[k % 4], synthetic.CAPS[(k + 1) % 4]),
        power=1.0,
        capacity=500.0,
        reserve=10.0,
    )
    for k in range(4)
)
RESOURCES = (
    ResourceSpec(id="ws0"),
    ResourceSpec(id="ws1"),
    ResourceSpec(id="ws2"),
    ResourceSpec(id="ws3"),
    ResourceSpec(id="dock", shareable=True),
)


def _g(*resources: str) -> Attributes:
    return Attributes(x=0.0, y=0.0, caps=("lift",), work=5.0, resources=resources)


def declare(nodes: tuple[NodeSpec, ...], constraints: tuple[Constraint, ...] = ()) -> State:
    return evolve(
        initial_state(),
        MissionDeclared(
            mission="m",
            scenario="hand",
            seed=0,
            method="test",
            nodes=nodes,
            robots=ROBOTS,
            resources=RESOURCES,
            constraints=constraints,
        ),
    )


def cons(cid: str, type_: str, status: ConstraintStatus, *nodes: str, **kw: object) -> Constraint:
    return Constraint(id=cid, type=type_, scope=ConstraintScope(nodes=nodes), status=status, **kw)  # type: ignore[arg-type]


# A: a1 (ready, ws0, zone z1, makes "beam") -> a2 (needs beam, shareable dock)
# B: b1 (ready, ws0), b2 (ungrounded, zone z1, after a2)
# C: C1{c11, c12}, c2 (after a1): nothing exposed, one unit
# d: an executable root that needs the beam, uses the dock
HAND = (
    NodeSpec(id="A", executable=False),
    NodeSpec(id="a1", parent="A", attrs=_g("ws0"), contract=Contract(outputs=("beam",), zones=("z1",))),
    NodeSpec(
        id="a2", parent="A", preds=("a1",), attrs=_g("dock"), contract=Contract(preconditions=("beam",))
    ),
    NodeSpec(id="B", executable=False),
    NodeSpec(id="b1", parent="B", attrs=_g("ws0")),
    NodeSpec(id="b2", parent="B", preds=("a2",), contract=Contract(zones=("z1",))),
    NodeSpec(id="C", executable=False),
    NodeSpec(id="C1", parent="C", executable=False),
    NodeSpec(id="c11", parent="C1"),
    NodeSpec(id="c12", parent="C1"),
    NodeSpec(id="c2", parent="C", preds=("a1",)),
    NodeSpec(id="d", attrs=_g("dock"), contract=Contract(preconditions=("beam",))),
)


def hand(*constraints: Constraint) -> State:
    return declare(HAND, constraints)


def random_mission(seed: int, n: int = 30) -> MissionDeclared:
    """A random declared forest with nested composites, preds, tokens, zones, resources and constraints."""
    rng = np.random.default_rng(seed)
    specs: list[NodeSpec] = []
    composites: list[str] = []
    for t in range(int(rng.integers(2, 5))):
        specs.append(NodeSpec(id=f"R{t}", executable=False))
        composites.append(f"R{t}")
    for k in range(int(rng.integers(0, 5))):
        specs.append(
            NodeSpec(id=f"C{k}", parent=composites[int(rng.integers(len(composites)))], executable=False)
        )
        composites.append(f"C{k}")
    ids: list[str] = []
    pick = lambda pool, k: (
        tuple(sorted({pool[int(i)] for i in rng.integers(len(pool), size=k)})) if pool else ()
    )
    for i in range(n):
        nid = f"n{i:02d}"
        contract = Contract(
            outputs=pick(["t0", "t1", "t2"], int(rng.integers(0, 2))),
            preconditions=pick(["t0", "t1", "t2"], int(rng.integers(0, 2)) * int(rng.random() < 0.3)),
            zones=pick(["z0", "z1", "z2"], int(rng.random() < 0.3)),
            safety_critical=bool(rng.random() < 0.1),
        )
        attrs = None
        if rng.random() < 0.7:
            attrs = Attributes(
                x=0.0,
                y=0.0,
                caps=(synthetic.CAPS[int(rng.integers(4))],),
                work=float(rng.integers(3, 15)),
                resources=pick(["ws0", "ws1", "ws2", "ws3", "dock"], int(rng.random() < 0.4)),
            )
        parent = None if rng.random() < 0.1 else composites[int(rng.integers(len(composites)))]
        preds = pick(ids, int(rng.integers(0, 3))) if rng.random() < 0.6 else ()
        specs.append(NodeSpec(id=nid, parent=parent, preds=preds, attrs=attrs, contract=contract))
        ids.append(nid)
    constraints = []
    for k in range(int(rng.integers(0, 7))):
        constraints.append(
            Constraint(
                id=f"k{k}",
                type=("sync", "mutex", "spatial", "keepout", "order", "preference")[int(rng.integers(6))],
                scope=ConstraintScope(
                    nodes=tuple(ids[int(j)] for j in rng.integers(n, size=int(rng.integers(1, 4)))),
                    zones=pick(["z0", "z1"], int(rng.random() < 0.2)),
                    resources=pick(["ws0", "ws1"], int(rng.random() < 0.2)),
                ),
                status=list(CS)[int(rng.integers(len(CS)))],
                until=None if rng.random() < 0.7 else int(rng.integers(0, 200)),
                safety_critical=bool(rng.random() < 0.2),
            )
        )
    return MissionDeclared(
        mission=f"rand-{seed}",
        scenario="random",
        seed=seed,
        method="test",
        nodes=tuple(specs),
        robots=ROBOTS,
        resources=RESOURCES,
        constraints=tuple(constraints),
    )


def random_state(seed: int, steps: int) -> State:
    """A random mission driven `steps` events forward."""
    s = evolve(initial_state(), random_mission(seed))
    return fold(s, synthetic.drive(s, seed=seed, max_events=steps))


# -- the hand-built forest --------------------------------------------------------------------------------------


def test_units_open_exposed_branches_and_keep_quiet_ones_whole() -> None:
    ect = derive_ect(hand())
    assert [u.anchor for u in ect.units] == ["C", "a1", "a2", "b1", "b2", "d"]
    assert {u.anchor: u.nodes for u in ect.units}["C"] == ("C", "C1", "c11", "c12", "c2")
    assert ect.spine == {"A": ("a1", "a2"), "B": ("b1", "b2")}
    assert ect.unit_of("c12") == "C" and ect.unit_of("A") is None and ect.cover("A") == ("a1", "a2")


def test_contract_edges_on_the_hand_forest() -> None:
    ect = derive_ect(hand())
    got = {(e.type, e.a, e.b, e.source) for e in ect.edges}
    assert got == {
        ("pre", "a1", "a2", "pred:a1->a2"),
        ("pre", "a2", "b2", "pred:a2->b2"),
        ("pre", "a1", "C", "pred:a1->c2"),
        ("flow", "a1", "a2", "token:beam:a1->a2"),
        ("flow", "a1", "d", "token:beam:a1->d"),
        ("mutex", "a1", "b1", "resource:ws0"),
        ("spatial", "a1", "b2", "zone:z1"),
    }
    assert ect_summary(ect) == {
        "units": 6,
        "edges": {"pre": 3, "flow": 2, "mutex": 1, "sync": 0, "spatial": 1, "soft": 0},
    }


def test_a_candidate_constraint_adds_no_hard_edge() -> None:
    base = derive_ect(hand())
    for status in (CS.CANDIDATE, CS.REJECTED, CS.EXPIRED):
        assert derive_ect(hand(cons("k1", "sync", status, "b1", "d"))).edges == base.edges


def test_a_verified_hard_constraint_does() -> None:
    ect = derive_ect(
        hand(
            cons("k1", "sync", CS.VERIFIED_HARD, "b1", "d"), cons("k2", "order", CS.VERIFIED_HARD, "d", "c11")
        )
    )
    got = {(e.type, e.a, e.b, e.source) for e in ect.edges} - {
        (e.type, e.a, e.b, e.source) for e in derive_ect(hand()).edges
    }
    assert got == {("sync", "b1", "d", "constraint:k1"), ("pre", "d", "C", "constraint:k2")}
    assert "C" in hard_closure(ect, ["b1"])


def test_an_expired_lifetime_removes_a_verified_hard_edge() -> None:
    s = hand(cons("k1", "sync", CS.VERIFIED_HARD, "b1", "d", until=5))
    assert ect_summary(derive_ect(s))["edges"]["sync"] == 1  # type: ignore[index]
    assert ect_summary(derive_ect(msgspec.structs.replace(s, clock=msgspec.structs.replace(s.clock, tick=5))))["edges"]["sync"] == 0  # type: ignore[index]


def test_a_soft_edge_never_enters_the_closure() -> None:
    s = hand(
        cons("k1", "preference", CS.VERIFIED_HARD, "d", "b1"), cons("k2", "sync", CS.VERIFIED_SOFT, "C", "b2")
    )
    ect = derive_ect(s)
    assert {(e.a, e.b) for e in ect.edges if e.type == "soft"} == {("b1", "d"), ("C", "b2")}
    assert hard_closure(ect, ["d"]) == {"d"}
    assert hard_closure(ect, ["C"]) == {"C"}


def test_a_protective_hold_adds_no_edge() -> None:
    held = hand(
        cons("k1", "sync", CS.PROTECTIVE, "b1", "d", safety_critical=True),
        cons("k2", "keepout", CS.PROTECTIVE, "a2", "C"),
    )
    assert derive_ect(held).edges == derive_ect(hand()).edges


def test_closure_goes_downstream_over_pre_and_flow_and_both_ways_over_mutex() -> None:
    ect = derive_ect(hand())
    # a2 -> b2 downstream; b2 ~ a1 over zone z1; a1 ~ b1 over ws0; a1 -> C, d downstream
    assert hard_closure(ect, ["a2"]) == {"a2", "b2", "a1", "b1", "C", "d"}
    assert hard_closure(ect, ["d"]) == {"d"}  # a consumer does not reach back into its producer
    assert hard_closure(ect, ["C"]) == {"C"}


def test_edges_match_a_networkx_oracle_on_the_hand_forest() -> None:
    for s in (
        hand(),
        hand(
            cons("k1", "spatial", CS.VERIFIED_HARD, "b1", "c2"),
            cons("k2", "mutex", CS.VERIFIED_HARD, "A", "d"),
        ),
    ):
        assert _edge_set(derive_ect(s)) == _oracle_edges(s)


# -- networkx oracle --------------------------------------------------------------------------------------------


def _oracle_units(s: State) -> tuple[nx.DiGraph, dict[str, str], dict[str, set[str]]]:
    """Units by their definition: anchors are the shallowest nodes that are executable or hide no exposed work."""
    tree = nx.DiGraph()
    tree.add_nodes_from(s.forest.nodes)
    tree.add_edges_from((n.parent, n.id) for n in s.forest.nodes.values() if n.parent is not None)

    def closed(v: str) -> bool:
        node = s.forest.nodes[v]
        return node.executable or not any(
            s.forest.nodes[w].executable and s.forest.nodes[w].state in EXPOSED for w in nx.descendants(tree, v)
        )

    anchors = {v for v in s.forest.nodes if closed(v) and not any(closed(a) for a in nx.ancestors(tree, v))}
    owner: dict[str, str] = {}
    for a in anchors:
        for v in {a} | nx.descendants(tree, a):
            owner[v] = a
    cover = {
        v: ({owner[v]} if v in owner else {a for a in anchors if a in nx.descendants(tree, v)})
        for v in s.forest.nodes
    }
    return tree, owner, cover


def _oracle_edges(s: State) -> set[tuple[str, str, str, str]]:
    _, _, cover = _oracle_units(s)
    live = lambda n: s.forest.nodes[n].state not in (NodeState.COMPLETED, NodeState.ABANDONED)
    out: set[tuple[str, str, str, str]] = set()
    prec = nx.DiGraph((p, n.id) for n in s.forest.nodes.values() for p in n.preds)
    for p, v in prec.edges:
        out |= {("pre", a, b, f"pred:{p}->{v}") for a in cover[p] for b in cover[v] if a != b}
    flow = nx.MultiDiGraph()
    for p in s.forest.nodes.values():
        for c in s.forest.nodes.values():
            for tok in set(p.contract.outputs) & set(c.contract.preconditions):
                if p.id != c.id:
                    flow.add_edge(p.id, c.id, key=tok)
    for p, c, tok in flow.edges(keys=True):
        out |= {("flow", a, b, f"token:{tok}:{p}->{c}") for a in cover[p] for b in cover[c] if a != b}
    bip = nx.Graph()
    for n in s.forest.nodes.values():
        if live(n.id) and n.attrs is not None:
            bip.add_edges_from((("r", r), n.id) for r in n.attrs.resources if not s.board.resources[r].shareable)
        if live(n.id):
            bip.add_edges_from((("z", z), n.id) for z in n.contract.zones)
    for key in [x for x in bip if isinstance(x, tuple)]:
        us = {a for v in bip[key] for a in cover[v]}
        kind, src = ("mutex", f"resource:{key[1]}") if key[0] == "r" else ("spatial", f"zone:{key[1]}")
        out |= {(kind, a, b, src) for a in us for b in us if a < b}
    users: dict[str, set[str]] = {}
    for v in bip:
        if isinstance(v, tuple):
            users[f"{v[0]}:{v[1]}"] = {a for w in bip[v] for a in cover[w]}
    for n in s.forest.nodes.values():  # shareable resources couple only through constraints
        if live(n.id) and n.attrs is not None:
            for r in n.attrs.resources:
                users.setdefault(f"r:{r}", set()).update(cover[n.id])
    for c in s.board.constraints.values():
        if c.status not in (CS.VERIFIED_HARD, CS.VERIFIED_SOFT) or (
            c.until is not None and c.until <= s.clock.tick
        ):
            continue
        src = f"constraint:{c.id}"
        soft = c.status is CS.VERIFIED_SOFT or c.type == "preference"
        if c.type == "order" and not soft:
            chain = (
                nx.path_graph(c.scope.nodes, create_using=nx.DiGraph)
                if len(c.scope.nodes) > 1
                else nx.DiGraph()
            )
            for x, y in chain.edges:
                out |= {("pre", a, b, src) for a in cover[x] for b in cover[y] if a != b}
            continue
        kind = (
            "soft"
            if soft
            else {"sync": "sync", "mutex": "mutex", "spatial": "spatial", "keepout": "spatial"}.get(c.type)
        )
        if kind is None:
            continue
        us = {a for v in c.scope.nodes for a in cover[v]}
        us |= {a for z in c.scope.zones for a in users.get(f"z:{z}", ())}
        us |= {a for r in c.scope.resources for a in users.get(f"r:{r}", ())}
        out |= {(kind, a, b, src) for a in us for b in us if a < b}
    return out


def _edge_set(ect: ECT) -> set[tuple[str, str, str, str]]:
    return {(e.type, e.a, e.b, e.source) for e in ect.edges}


# -- properties over random missions ----------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 250))
def test_a_branch_and_its_descendant_are_never_both_units(seed: int, steps: int) -> None:
    s = random_state(seed, steps)
    ect = derive_ect(s)
    anchors = {u.anchor for u in ect.units}
    for a in anchors:
        p = s.forest.nodes[a].parent
        while p is not None:
            assert p not in anchors
            p = s.forest.nodes[p].parent
    members = [v for u in ect.units for v in u.nodes]
    assert len(members) == len(set(members))
    assert set(members) | set(ect.spine) == set(s.forest.nodes) and not set(members) & set(ect.spine)
    assert all(s.forest.nodes[v].executable is False for v in ect.spine)
    assert all(ect.unit_of(v) is not None for v in s.forest.nodes if s.forest.nodes[v].executable)
    _, owner, _ = _oracle_units(s)
    assert owner == ect.index


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 250))
def test_hard_closure_equals_networkx_descendants(seed: int, steps: int) -> None:
    s = random_state(seed, steps)
    ect = derive_ect(s)
    g = nx.DiGraph()
    g.add_nodes_from(u.anchor for u in ect.units)
    for e in ect.edges:
        if e.type in HARD_TYPES:
            g.add_edge(e.a, e.b)
            if e.type not in ("pre", "flow"):
                g.add_edge(e.b, e.a)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        start = {ect.units[int(i)].anchor for i in rng.integers(len(ect.units), size=2)}
        want = set(start).union(*(nx.descendants(g, a) for a in start))
        assert hard_closure(ect, start) == want


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 250), data=st.data())
def test_ect_is_deterministic_and_independent_of_dict_order(
    seed: int, steps: int, data: st.DataObject
) -> None:
    s = random_state(seed, steps)
    replace = msgspec.structs.replace

    def shuffle(d: dict[Any, Any]) -> dict[Any, Any]:
        items = list(d.items())
        return dict(items[i] for i in data.draw(st.permutations(range(len(items)))))

    b = s.board
    shuffled = replace(
        s,
        forest=replace(s.forest, nodes=shuffle(s.forest.nodes), roots=tuple(reversed(s.forest.roots))),
        board=replace(b, constraints=shuffle(b.constraints), resources=shuffle(b.resources), locks=shuffle(b.locks),
                      tasks=shuffle(b.tasks)),
    )
    assert canonical(derive_ect(shuffled)) == canonical(derive_ect(s)) == canonical(derive_ect(s))
    assert list(derive_ect(s).edges) == sorted(
        derive_ect(s).edges, key=lambda e: (e.type, e.a, e.b, e.source)
    )


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), steps=st.integers(0, 250))
def test_edges_match_the_networkx_oracle_on_random_missions(seed: int, steps: int) -> None:
    s = random_state(seed, steps)
    assert _edge_set(derive_ect(s)) == _oracle_edges(s)


def test_summary_always_lists_all_six_edge_types() -> None:
    s = evolve(initial_state(), synthetic.declaration(nodes=5, robots=1, trees=1))
    summary = ect_summary(derive_ect(s))
    assert list(summary["edges"]) == list(EDGE_TYPES)  # type: ignore[arg-type]
