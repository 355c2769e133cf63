"""Derived values of the mission state, remembered in one explicit object the caller owns and passes in.

The core keeps no module-level mutable state (docs/design.md rule 14). Everything the verifier, the frontier and the belief
map derive from a State — the decoded prior grids, the risk-aware cost field and its rows, the surveyed and
forbidden cells, the belief view a path is judged in, a path's walk and travel result, the constraint index, the
produced outputs, a node's frontier test, the last frontier, the flat blackboard's view — is a pure function of a few of the State's dicts or
records; a proposal's items indexed by node and robot are a pure function of the (frozen) proposal. Copy-on-write
`evolve` replaces a dict whenever it writes to it, so the identity of those dicts (checked with `is`, never by
`id()` alone) together with the tick is a sound version key: a hit can never return a value for different inputs,
so a cache changes only speed, never a verdict.

`Derived` is only storage; each reader keeps its own keying rule next to the computation it memoises
(governor.derive.beliefs, governor.state.blackboard via `constraint_index`, governor.derive.frontier, governor.verify). The decision
cycle owns one `Derived` for the mission and hands it to every `frontier`, `verify` and belief query of its
thread; a caller that passes `None` gets every value computed afresh. Each table is small and bounded: a
remembered entry is dropped oldest-first past `SIZE`, the path and proposal tables are emptied whole past
`TRAVEL_SIZE` and `READ_SIZE`, and the path table also whenever the cost rows change (a walk summed on other
rows is never reused, and each entry would pin its rows and view: measured on XL, 147 outdated row pairs, 129 MB); the belief view and the frontier tests keep only the latest state's."""

from __future__ import annotations

from typing import Any

from governor.state.blackboard import ConstraintIndex
from governor.model import Constraint

SIZE = 8
TRAVEL_SIZE = 4096
READ_SIZE = 1024
_INDEXES = 4


class Derived:
    """The derived values of one governor's states, each table keyed by what its value is computed from."""

    __slots__ = ("maps", "fields", "rows", "forbidden", "surveyed", "travel", "indexes", "outputs", "frontier",
                 "view", "ready", "read", "flat",
                 "travel_rows", "travel_cells")

    def __init__(self) -> None:
        self.maps: dict[Any, Any] = {}
        self.fields: dict[Any, Any] = {}
        self.rows: dict[Any, Any] = {}
        self.forbidden: dict[Any, Any] = {}
        self.surveyed: dict[Any, Any] = {}
        self.travel: dict[Any, Any] = {}
        self.indexes: list[tuple[dict[str, Constraint], int, ConstraintIndex]] = []
        self.outputs: list[tuple[Any, frozenset[str]]] = []
        self.frontier: tuple[Any, ...] | None = None
        self.view: Any = None
        self.read: dict[int, Any] = {}
        self.ready: tuple[dict[str, Any], dict[str, str | None]] | None = None
        self.flat: dict[Any, Any] = {}  # governor.derive.flatboard: the flat views of the latest node and robot dicts
        self.travel_rows: Any = None  # the cost rows every walk in `travel` was summed on,
        self.travel_cells: Any = None  # as they were when they reflected these measured cells


def remember(table: dict[Any, Any], key: Any, value: Any) -> None:
    """Store `value` under `key`, dropping the oldest entry once the table holds SIZE."""
    if len(table) >= SIZE:
        table.pop(next(iter(table)))
    table[key] = value


def constraint_index(constraints: dict[str, Constraint], tick: int, cache: Derived | None) -> ConstraintIndex:
    """The ConstraintIndex of `constraints` at `tick`, shared through `cache` (fresh when it is None)."""
    if cache is None:
        return ConstraintIndex(constraints, tick)
    known = cache.indexes
    for cs, at, idx in known:
        if cs is constraints and at == tick:
            return idx
    idx = ConstraintIndex(constraints, tick)
    known.insert(0, (constraints, tick, idx))
    del known[_INDEXES:]
    return idx
