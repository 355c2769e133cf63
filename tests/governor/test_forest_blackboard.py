"""The task forest's one readiness query and the blackboard's one constraint index, read as the mission reads them:
Pred(v, t) through ancestors, an ancestor's halt, protective holds that expire at their tick, and hard couplings."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from governor.state.blackboard import ConstraintIndex
from governor.derive.cache import Derived, constraint_index
from governor.events import Params
from governor.state.forest import Readiness, blocker, preds_done
from governor.model import Constraint, ConstraintScope, ConstraintStatus, Contract, Node, NodeState

STATES = [NodeState.OPEN, NodeState.READY, NodeState.COMPLETED, NodeState.BLOCKED, NodeState.FROZEN,
          NodeState.ABANDONED, NodeState.COMMITTED]


class _Plain:
    """A ForestView over a plain nodes dict (no overlay)."""

    def __init__(self, nodes: dict[str, Node]) -> None:
        self.nodes = nodes

    def state_of(self, nid: str) -> NodeState | None:
        node = self.nodes.get(nid)
        return node.state if node is not None else None

    def preds_of(self, nid: str) -> tuple[str, ...]:
        return self.nodes[nid].preds

    def parent_of(self, nid: str) -> str | None:
        return self.nodes[nid].parent


def _node(nid: str, state: NodeState, parent: str | None = None, preds: tuple[str, ...] = (),
          executable: bool = True) -> Node:
    return Node(id=nid, parent=parent, tree="t", executable=executable, preds=preds, contract=Contract(), attrs=None,
                expandable=False, state=state)


def _site(states: dict[str, NodeState]) -> dict[str, Node]:
    """Composite A (after x) holds composite B, which holds b1 (after y)."""
    return {
        "x": _node("x", states.get("x", NodeState.COMPLETED)),
        "y": _node("y", states.get("y", NodeState.COMPLETED)),
        "A": _node("A", states.get("A", NodeState.OPEN), preds=("x",), executable=False),
        "B": _node("B", states.get("B", NodeState.OPEN), parent="A", executable=False),
        "b1": _node("b1", NodeState.READY, parent="B", preds=("y",)),
    }


def test_a_grandparents_predecessor_gates_the_leaf() -> None:
    nodes = _site({"x": NodeState.OPEN})
    assert not Readiness(nodes).ready(nodes["b1"]) and not preds_done(nodes, nodes["b1"])
    assert blocker("b1", _Plain(nodes), len(nodes)) == ("pred", "x", NodeState.OPEN)


def test_a_halted_ancestor_holds_the_leaf_but_not_pred() -> None:
    for halted in (NodeState.BLOCKED, NodeState.FROZEN, NodeState.ABANDONED):
        nodes = _site({"B": halted})
        assert not Readiness(nodes).ready(nodes["b1"])
        assert preds_done(nodes, nodes["b1"])  # Pred alone ignores halts
        assert blocker("b1", _Plain(nodes), len(nodes)) == ("held", "B", halted)


def test_a_protective_hold_on_an_ancestor_holds_the_leaf_for_the_frontier_only() -> None:
    nodes = _site({})
    assert Readiness(nodes).ready(nodes["b1"])
    assert not Readiness(nodes, frozenset({"A"})).ready(nodes["b1"])


@settings(max_examples=200, deadline=None)
@given(st.fixed_dictionaries({k: st.sampled_from(STATES) for k in ("x", "y", "A", "B")}))
def test_the_memoised_query_and_the_explaining_walk_agree(states: dict[str, NodeState]) -> None:
    nodes = _site(states)
    query = Readiness(nodes)
    for nid in ("B", "b1", "b1"):  # a second ask reads the memo
        assert query.ready(nodes[nid]) == (blocker(nid, _Plain(nodes), len(nodes)) is None)


def _con(cid: str, status: ConstraintStatus, until: int | None = None, type_: str = "keepout",
         **scope: tuple[object, ...]) -> Constraint:
    scoped = ConstraintScope(**scope)  # type: ignore[arg-type]
    return Constraint(id=cid, type=type_, scope=scoped, status=status, until=until)


def test_the_index_names_the_first_live_hold_and_forgets_expired_ones() -> None:
    cs = {
        "h2": _con("h2", ConstraintStatus.PROTECTIVE, nodes=("a",), cells=(5,)),
        "h1": _con("h1", ConstraintStatus.PROTECTIVE, until=10, nodes=("a",), zones=("z",)),
        "k": _con("k", ConstraintStatus.VERIFIED_HARD, cells=(7,)),
        "o": _con("o", ConstraintStatus.VERIFIED_HARD, type_="order", nodes=("a", "b")),
        "soft": _con("soft", ConstraintStatus.VERIFIED_SOFT, nodes=("c",), cells=(9,)),
    }
    early = ConstraintIndex(cs, 9)
    assert early.hold_nodes == {"a": "h1"} and early.hold_zones == {"z": "h1"} and early.protective == ("h1", "h2")
    assert early.forbidden == {5, 7} and [c.id for c in early.hard_by_node["b"]] == ["o"]
    late = ConstraintIndex(cs, 10)  # h1's `until` is the tick: expired
    assert late.hold_nodes == {"a": "h2"} and late.holds() == (frozenset({"a"}), frozenset(), frozenset())
    assert late.protective == ("h2",)


def test_the_cache_shares_one_index_per_constraints_dict_and_tick() -> None:
    cs = {"h": _con("h", ConstraintStatus.PROTECTIVE, nodes=("a",))}
    cache = Derived()
    first = constraint_index(cs, 3, cache)
    assert constraint_index(cs, 3, cache) is first
    assert constraint_index(cs, 4, cache) is not first
    assert constraint_index(dict(cs), 3, cache) is not first  # another dict is never taken for this one
    assert constraint_index(cs, 3, None) is not first


def test_records_keep_their_canonical_home_in_state() -> None:
    from governor.state import blackboard, state

    assert state.TaskRecord is blackboard.TaskRecord and state.Lock is blackboard.Lock
    mission = state.Mission(mission="m", scenario="synthetic", seed=0, method="test", params=Params())
    lock = state.Lock(resource="r", node="n", holders=("a",), start=0, end=1)
    s = state.State(mission=mission, board=blackboard.Blackboard(locks={"r": (lock,)}))
    assert state.decode_state(state.state_bytes(s)) == s
