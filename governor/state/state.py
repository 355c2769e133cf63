"""The canonical mission state: the task forest F_t and the governed blackboard B_t, composed of named parts.

`State` = mission (the declaration), clock (epoch, tick, ended), forest (F_t: `TaskForest`), board (B_t's live
records: `Blackboard`), belief (B^world: `WorldBelief`, the prior plus the cells measured, blocked and seen since)
and books (the governance bookkeeping: commits, repairs, refused inputs, counters). A ledger that declares no
mission yet is `Undeclared`, a different type: the fold starts there and the declaration event makes the first
State, so a State's mission is never missing and no reader of one checks for it. B_t in the appendix's seven
record groups is the board plus the belief. Each part is a struct in its own module, with the functions that
read it beside it; a reader names the part it reads (`state.forest.nodes`, `state.board.robots`), so which part an
event touches is visible at every call site. The blackboard keeps *live* records; the full history of every
record is the ledger itself (see replay.provenance), which keeps snapshots small and copy-on-write cheap.

A State is treated as immutable: the fold never edits one, it returns a new State that shares every untouched
part and dict with its input (copy-on-write per part and per dict through governor.fold.draft, records are
frozen). The ECT is not here: it is derived (ect.py). `digest(state)` is sha256 of the canonical encoding, so two
replicas, runs or versions compare in one line; a snapshot encoded in another layout does not decode
(`forbid_unknown_fields`), and the rebuild reports it as a rejected cache."""

from __future__ import annotations

import hashlib

import msgspec

from governor.codec import canonical_state
from governor.events import Params
from governor.model import BlackboardMode, NodeState
from governor.state.belief import WorldBelief
from governor.state.blackboard import Blackboard, Lock, RepairRecord, RobotRecord, TaskRecord
from governor.state.books import Books
from governor.state.clock import Clock
from governor.state.forest import TaskForest

__all__ = [
    "Lock",
    "Mission",
    "RepairRecord",
    "RobotRecord",
    "State",
    "TaskRecord",
    "Undeclared",
    "decode_state",
    "digest_of",
    "node_counts",
    "state_bytes",
    "state_digest",
]


class Mission(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    mission: str
    scenario: str
    seed: int
    method: str
    params: Params
    blackboard: BlackboardMode | msgspec.UnsetType = msgspec.UNSET  # FLAT or UNSET (governed), from the declaration


class Undeclared(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The ledger before its first event: no mission yet, so nothing but the version (0); its declaration makes a
    State."""

    version: int = 0


class State(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """(F_t, B_t) of a declared mission at `version` (= number of events folded). Never mutate one outside
    `governor.fold.draft.Draft`."""

    mission: Mission
    version: int = 0
    clock: Clock = msgspec.field(default_factory=Clock)
    forest: TaskForest = msgspec.field(default_factory=TaskForest)
    board: Blackboard = msgspec.field(default_factory=Blackboard)
    belief: WorldBelief = msgspec.field(default_factory=WorldBelief)
    books: Books = msgspec.field(default_factory=Books)


_SORTED = msgspec.json.Encoder(order="sorted")


def state_bytes(state: State | Undeclared) -> bytes:
    """Canonical encoding of a state (the snapshot format): the bytes of `governor.codec.canonical_state`. A State
    is encoded directly, every struct field and dict key sorted, after giving its cell-keyed dicts their keys'
    string forms — the same bytes without building the whole state as Python builtins first (about 1.6x faster on
    a Medium state; tests/governor/test_state_bytes.py compares the two on every state of recorded missions)."""
    if isinstance(state, State):
        return _SORTED.encode(_str_keyed(state))
    return canonical_state(state)


def _str_keyed(state: State) -> State:
    """`state` with the belief's cell-keyed dicts keyed by str(cell) (for encoding only: never folded)."""
    b = state.belief
    return msgspec.structs.replace(state, belief=msgspec.structs.replace(
        b, cells={str(k): v for k, v in b.cells.items()}, blocked={str(k): v for k, v in b.blocked.items()},
        sensed={str(k): v for k, v in b.sensed.items()}))


def state_digest(state: State | Undeclared) -> str:
    """sha256 of the canonical encoding."""
    return digest_of(state_bytes(state))


def digest_of(encoded: bytes) -> str:
    """The state digest of a state's canonical encoding (`state_bytes`): one encoding serves a snapshot's bytes
    and its digest."""
    return hashlib.sha256(encoded).hexdigest()


_STATE_DECODER = msgspec.json.Decoder(State)


def decode_state(data: bytes) -> State:
    """A state from its canonical encoding; msgspec errors on bad bytes."""
    return _STATE_DECODER.decode(data)


def node_counts(state: State) -> dict[str, int]:
    """How many executable nodes are in each node state (every state listed, zeros included)."""
    counts = {s.value: 0 for s in NodeState}
    for node in state.forest.nodes.values():
        if node.executable:
            counts[node.state.value] += 1
    return counts
