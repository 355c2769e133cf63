"""The flat blackboard as its readers see it (Policy blackboard="flat", the flat-BB ablation of paper §4).

A flat blackboard is a shared board of writes without ownership: nothing on it says which resource is held, what a
robot has already promised, or that work is taken. These views are what such a board shows its readers, and what
makes duplicates and lock conflicts possible, as the paper's flat-BB row shows:

- `board_view` — no resource locks (`locks` empty) and no robot traces: Ω_res sees no holder, Ω_eng and Ω_temp no
  earlier promise of the robot. The gate (governor.gates.flat) judges every proposal on it, with the
  nodes a proposal commits again (`governor.fold.board_delta.rewritten`: committed or running work whose first change
  is a COMMIT) shown ready (`untaken`), so a second assignment is judged like a first one; every other node keeps
  its state, so a repair still releases active work as it would on any board.
- `open_to_bids` — the frontier's view: `board_view` with committed work that has not started shown ready. Work on
  a locked resource and work a robot has been given but not begun stay open to bids; work a robot has started is
  not (its feedback reports it, so a flat board shows it as being worked on).

The fold writes such a second assignment instead of refusing it (governor.fold.board_delta) and the independent auditor
counts it as a duplicate. `board_view` and `open_to_bids` are pure functions of the state's node, lock and robot
dicts, remembered in the caller's Derived cache by their identity (governor.derive.cache), so many readers of one state
pay for them once and the verifier's own caches, keyed on the views' dicts, keep hitting."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import msgspec

from governor.derive.cache import Derived
from governor.model import Node, NodeState
from governor.state.state import State

replace = msgspec.structs.replace


def board_view(state: State, cache: Derived | None = None) -> State:
    """The state without locks and robot traces."""
    memo: dict[Any, Any] = cache.flat if cache is not None else {}
    robots = _remembered(memo, "robots", state.board.robots, lambda: {
        rid: replace(r, trace=()) if r.trace else r for rid, r in state.board.robots.items()})
    no_locks = memo.setdefault("locks", {})  # one empty dict per cache, so lock-keyed caches keep hitting
    return replace(state, board=replace(state.board, robots=robots, locks=no_locks))


def open_to_bids(state: State, cache: Derived | None = None) -> State:
    """`board_view` with every executable node that is committed but not started shown ready (for the frontier)."""
    memo: dict[Any, Any] = cache.flat if cache is not None else {}
    forest = state.forest
    nodes = _remembered(memo, "nodes", forest.nodes, lambda: _shown_ready(forest.nodes, _committed(forest.nodes)))
    return replace(board_view(state, cache), forest=replace(forest, nodes=nodes))


def untaken(state: State, nodes: Iterable[str]) -> State:
    """`state` with the named nodes shown ready (the nodes a proposal commits again)."""
    named = set(nodes)
    if not named:
        return state
    return replace(state, forest=replace(state.forest, nodes=_shown_ready(state.forest.nodes, named)))


def _committed(nodes: dict[str, Node]) -> set[str]:
    committed = NodeState.COMMITTED
    return {nid for nid, n in nodes.items() if n.state is committed and n.executable}


def _shown_ready(nodes: dict[str, Node], named: set[str]) -> dict[str, Node]:
    if not named:
        return nodes
    out = dict(nodes)
    for nid in named:
        out[nid] = replace(nodes[nid], state=NodeState.READY)
    return out


def _remembered(memo: dict[Any, Any], key: str, source: dict[str, Any],
                make: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """The view of `source` under `key`, made again only when `source` is another dict than last time."""
    hit = memo.get(key)
    if hit is not None and hit[0] is source:
        return hit[1]  # type: ignore[no-any-return]
    out = make()
    memo[key] = (source, out)
    return out
