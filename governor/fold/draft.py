"""A State under construction: the one place a State is written, one typed copy-on-write draft per part.

Folding must be cheap and must never touch its input. A `Draft` starts as a shallow copy of a State whose parts
(forest, board, belief, books) are the input's own. The first write to a part replaces it in the working State by
a shallow copy, and the first write to one of its dicts replaces that dict by a copy; so reads through
`draft.state` see every change applied so far, the input State is never modified, and a fold of many events copies
each part and each dict at most once. Each part has its own draft class whose methods name the dict they return
for writing (`draft.board.tasks()`), so every write site says, and the type checker knows, what it writes. The
clock and the mission are frozen values, replaced whole. Records inside dicts are frozen and are replaced, never
edited. An event that does not apply raises a GovernorError and the Draft must be discarded."""

from __future__ import annotations

import msgspec

from governor.errors import NotApplicable
from governor.model import CellBelief, Constraint, Node, ResourceSpec
from governor.proposals import Proposal, Verdict
from governor.state.belief import Cells, WorldBelief
from governor.state.blackboard import Blackboard, Lock, RepairRecord, RobotRecord, TaskRecord
from governor.state.books import Books
from governor.state.forest import Nodes, Succ, TaskForest
from governor.state.state import State

replace = msgspec.structs.replace


class ForestDraft:
    """Writes to the forest of a working State; keeps a successor index for the life of the draft."""

    __slots__ = ("_state", "_src", "succ", "own_succ")

    def __init__(self, state: State) -> None:
        self._state, self._src = state, state.forest
        nodes = state.forest.nodes
        # the successor index the source's nodes carry, shared until this draft adds an edge (then copied)
        self.succ: Succ | None = nodes.succ if isinstance(nodes, Nodes) else None
        self.own_succ = False

    @property
    def source_nodes(self) -> dict[str, Node]:
        """The nodes of the State this draft started from (never written by it)."""
        return self._src.nodes

    def part(self) -> TaskForest:
        """The working forest, copied from the source on first write."""
        f = self._state.forest
        if f is self._src:
            f = self._state.forest = replace(f)
        return f

    def nodes(self) -> Nodes:
        """The nodes, for writing."""
        f = self.part()
        if f.nodes is self._src.nodes:
            f.nodes = Nodes.written_from(f.nodes, self.succ)
        return f.nodes  # type: ignore[return-value]


class BoardDraft:
    """Writes to the blackboard of a working State."""

    __slots__ = ("_state", "_src")

    def __init__(self, state: State) -> None:
        self._state, self._src = state, state.board

    def part(self) -> Blackboard:
        """The working blackboard, copied from the source on first write."""
        b = self._state.board
        if b is self._src:
            b = self._state.board = replace(b)
        return b

    def tasks(self) -> dict[str, TaskRecord]:
        """The task records, for writing."""
        b = self.part()
        if b.tasks is self._src.tasks:
            b.tasks = dict(b.tasks)
        return b.tasks

    def robots(self) -> dict[str, RobotRecord]:
        """The robot records, for writing."""
        b = self.part()
        if b.robots is self._src.robots:
            b.robots = dict(b.robots)
        return b.robots

    def resources(self) -> dict[str, ResourceSpec]:
        """The resources, for writing."""
        b = self.part()
        if b.resources is self._src.resources:
            b.resources = dict(b.resources)
        return b.resources

    def locks(self) -> dict[str, tuple[Lock, ...]]:
        """The locks by resource, for writing."""
        b = self.part()
        if b.locks is self._src.locks:
            b.locks = dict(b.locks)
        return b.locks

    def proposals(self) -> dict[str, Proposal]:
        """The proposals under consideration, for writing."""
        b = self.part()
        if b.proposals is self._src.proposals:
            b.proposals = dict(b.proposals)
        return b.proposals

    def verifications(self) -> dict[str, Verdict]:
        """The latest verdict per node, for writing."""
        b = self.part()
        if b.verifications is self._src.verifications:
            b.verifications = dict(b.verifications)
        return b.verifications

    def rejections(self) -> dict[str, int]:
        """The failed-predicate counts, for writing."""
        b = self.part()
        if b.rejections is self._src.rejections:
            b.rejections = dict(b.rejections)
        return b.rejections

    def constraints(self) -> dict[str, Constraint]:
        """The scene constraints, for writing."""
        b = self.part()
        if b.constraints is self._src.constraints:
            b.constraints = dict(b.constraints)
        return b.constraints


class BeliefDraft:
    """Writes to the world belief of a working State."""

    __slots__ = ("_state", "_src")

    def __init__(self, state: State) -> None:
        self._state, self._src = state, state.belief

    def part(self) -> WorldBelief:
        """The working belief, copied from the source on first write."""
        w = self._state.belief
        if w is self._src:
            w = self._state.belief = replace(w)
        return w

    def cells(self) -> dict[int, CellBelief]:
        """The measured cells, for writing."""
        w = self.part()
        if w.cells is self._src.cells:
            w.cells = Cells.written_from(w.cells)  # it records the cells this fold writes (governor.state.belief)
        return w.cells

    def blocked(self) -> dict[int, str]:
        """The cells believed blocked, for writing."""
        w = self.part()
        if w.blocked is self._src.blocked:
            w.blocked = dict(w.blocked)
        return w.blocked

    def sensed(self) -> dict[int, str]:
        """The cells seen free, for writing."""
        w = self.part()
        if w.sensed is self._src.sensed:
            w.sensed = dict(w.sensed)
        return w.sensed


class BooksDraft:
    """Writes to the bookkeeping of a working State."""

    __slots__ = ("_state", "_src")

    def __init__(self, state: State) -> None:
        self._state, self._src = state, state.books

    def part(self) -> Books:
        """The working books, copied from the source on first write."""
        k = self._state.books
        if k is self._src:
            k = self._state.books = replace(k)
        return k

    def committed(self) -> dict[str, int]:
        """The commit version per proposal, for writing."""
        k = self.part()
        if k.committed is self._src.committed:
            k.committed = dict(k.committed)
        return k.committed

    def repairs(self) -> dict[str, RepairRecord]:
        """The repairs, for writing."""
        k = self.part()
        if k.repairs is self._src.repairs:
            k.repairs = dict(k.repairs)
        return k.repairs

    def inputs_rejected(self) -> dict[str, int]:
        """The refused inputs by reason, for writing."""
        k = self.part()
        if k.inputs_rejected is self._src.inputs_rejected:
            k.inputs_rejected = dict(k.inputs_rejected)
        return k.inputs_rejected


class Draft:
    """A State under construction: reads through `state` see every change so far; the source is never modified."""

    __slots__ = ("state", "forest", "board", "belief", "books")

    def __init__(self, state: State) -> None:
        self.state = replace(state)
        self.forest = ForestDraft(self.state)
        self.board = BoardDraft(self.state)
        self.belief = BeliefDraft(self.state)
        self.books = BooksDraft(self.state)

    def node(self, node_id: str, kind: str) -> Node:
        """The node `node_id` (NotApplicable for `kind` if it is unknown)."""
        node = self.state.forest.nodes.get(node_id)
        if node is None:
            raise NotApplicable(kind, f"unknown node {node_id!r}")
        return node

    def freeze(self) -> State:
        """The finished State (the Draft must not be used afterwards)."""
        return self.state
