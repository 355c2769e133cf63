"""The canonical state and its one transition function, told as small mission stories."""

from __future__ import annotations

from typing import Any

import itertools

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import synthetic
from governor.codec import canonical
from governor.errors import GovernorError, IllegalTransition, NotApplicable, UndeclaredMission
from governor.events import (
    EVENT_KINDS,
    EpochStarted,
    FeedbackRecorded,
    NodeTransitioned,
    decode_event,
)
from governor.fold.draft import Draft
from governor.fold.evolve import apply, evolve, fold, initial_state
from governor.state.forest import Readiness
from governor.model import TRANSITIONS, NodeState, Trigger, next_state
from governor.state.state import decode_state, state_bytes, state_digest


def _mission(nodes: int = 30, robots: int = 4, seed: int = 3):
    return evolve(initial_state(), synthetic.declaration(nodes=nodes, robots=robots, seed=seed))


def _events(state, n: int | None = None, seed: int = 3):
    return list(synthetic.drive(state, seed=seed, max_events=n))


@pytest.mark.parametrize(("state", "trigger"), list(itertools.product(NodeState, Trigger)))
def test_transition_table_over_every_state_and_trigger(state: NodeState, trigger: Trigger) -> None:
    if (state, trigger) in TRANSITIONS:
        assert next_state("n", state, trigger) is TRANSITIONS[(state, trigger)]
    else:
        with pytest.raises(IllegalTransition) as err:
            next_state("n", state, trigger)
        assert err.value.state == state.value and err.value.trigger == trigger.value


def test_terminal_states_have_no_way_out() -> None:
    for (src, _), _dst in TRANSITIONS.items():
        assert src not in (NodeState.COMPLETED, NodeState.ABANDONED)


def test_declared_mission_marks_grounded_roots_ready_and_ungrounded_open() -> None:
    s = _mission()
    for node in s.forest.nodes.values():
        if not node.executable:
            assert node.state is NodeState.OPEN
        elif node.attrs is None or node.preds:
            assert node.state is NodeState.OPEN
        else:
            assert node.state is NodeState.READY


def test_an_illegal_trigger_is_a_typed_error_and_leaves_state_untouched() -> None:
    s = _mission()
    ready = next(n for n in s.forest.nodes.values() if n.state is NodeState.READY)
    before = state_bytes(s)
    with pytest.raises(IllegalTransition):
        evolve(s, NodeTransitioned(node=ready.id, trigger=Trigger.COMPLETE, tick=0))
    assert state_bytes(s) == before


def test_events_before_a_declaration_or_about_unknown_things_do_not_apply() -> None:
    with pytest.raises(UndeclaredMission):
        evolve(initial_state(), EpochStarted(epoch=1, tick=0))
    s = _mission()
    with pytest.raises(NotApplicable):
        evolve(s, FeedbackRecorded(epoch=0, robot="nobody", tick=0, x=0, y=0, energy=1))
    with pytest.raises(NotApplicable):
        evolve(s, NodeTransitioned(node="missing", trigger=Trigger.START, tick=0))


def test_a_synthetic_mission_runs_to_completion_by_folding() -> None:
    s = _mission(nodes=60, robots=6)
    end = fold(s, _events(s))
    counts = {n.state for n in end.forest.nodes.values()}
    assert counts == {NodeState.COMPLETED}
    assert end.books.commits == 60 and not end.board.locks
    assert all(not r.trace for r in end.board.robots.values())


def test_fold_equals_evolve_one_event_at_a_time() -> None:
    s = _mission()
    events = _events(s, 400)
    stepwise = s
    for e in events:
        stepwise = evolve(stepwise, e)
    assert state_digest(fold(s, events)) == state_digest(stepwise)
    assert stepwise.version == s.version + len(events)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), cut=st.integers(0, 300))
def test_evolve_never_mutates_its_input(seed: int, cut: int) -> None:
    s = _mission(seed=seed % 50)
    events = _events(s, cut + 1, seed=seed)
    prefix = fold(s, events[:cut])
    before = state_bytes(prefix)
    for e in events[cut:]:
        try:
            evolve(prefix, e)
        except GovernorError:
            pass
    assert state_bytes(prefix) == before


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), data=st.data())
def test_digest_is_independent_of_dict_insertion_order(seed: int, data: st.DataObject) -> None:
    s = fold(_mission(seed=seed % 20), _events(_mission(seed=seed % 20), 200, seed=seed))
    replace = msgspec.structs.replace

    def shuffle(d: dict[Any, Any]) -> dict[Any, Any]:
        items = list(d.items())
        return dict(items[i] for i in data.draw(st.permutations(range(len(items)))))

    b = s.board
    shuffled = replace(
        s,
        forest=replace(s.forest, nodes=shuffle(s.forest.nodes)),
        board=replace(b, tasks=shuffle(b.tasks), robots=shuffle(b.robots), locks=shuffle(b.locks)),
        books=replace(s.books, committed=shuffle(s.books.committed)),
    )
    assert state_digest(shuffled) == state_digest(s)


def test_state_round_trips_through_its_canonical_encoding() -> None:
    s = fold(_mission(), _events(_mission(), 300))
    assert state_digest(decode_state(state_bytes(s))) == state_digest(s)


def test_every_event_round_trips_and_an_unknown_kind_is_refused() -> None:
    s = _mission()
    events = _events(s, 300)
    assert {e.__struct_config__.tag for e in events} <= EVENT_KINDS
    for e in events:
        assert decode_event(canonical(e)) == e
    with pytest.raises(msgspec.ValidationError):
        decode_event(b'{"kind":"teleported","robot":"r01"}')


def _ready_from_scratch(state) -> set[str]:
    query = Readiness(state.forest.nodes)
    return {
        n.id
        for n in state.forest.nodes.values()
        if n.executable and n.attrs is not None and n.state in (NodeState.OPEN, NodeState.READY) and query.ready(n)
    }


@pytest.mark.parametrize("seed", [3, 4])
def test_one_draft_keeps_exactly_the_nodes_with_done_predecessors_ready(seed: int) -> None:
    """Folding through one Draft (its successor index kept across completions and inserts) leaves ready exactly
    the nodes a from-scratch readiness pass finds."""
    state = _mission(nodes=60, robots=5, seed=seed)
    draft = Draft(state)
    completions = 0
    for event in _events(state, seed=seed):
        apply(draft, event)
        s = draft.state
        completions += isinstance(event, NodeTransitioned) and event.trigger is Trigger.COMPLETE
        assert {n.id for n in s.forest.nodes.values() if n.state is NodeState.READY} == _ready_from_scratch(s)
    assert completions >= 10


def test_a_state_in_the_flat_layout_of_older_snapshots_does_not_decode() -> None:
    """A snapshot written before the State was composed of parts is refused (the rebuild reports it), never read."""
    flat = b'{"version":3,"mission":null,"epoch":1,"tick":0,"ended":false,"nodes":{},"roots":[],"robots":{}}'
    with pytest.raises(msgspec.ValidationError):
        decode_state(flat)
