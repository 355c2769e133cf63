"""The canonical mission state: the task forest F_t and the governed blackboard B_t, nothing else.

B_t holds the appendix's seven record groups: task projections (`tasks`, node-anchored b_v), robot states with
their committed traces Γ_r (`robots`), world beliefs (`world` prior + `cells` and `blocked` learnt since),
resource locks (`locks`), proposals under consideration (`proposals`), verification records (`verifications`: the
latest verdict per node, and `rejections` counting failed predicates), and scene-temporary constraints
(`constraints`). The blackboard keeps *live* records; the full history of every record is the ledger itself
(see replay.provenance), which keeps snapshots small and copy-on-write cheap.

A State is treated as immutable: `evolve` never edits one, it returns a new State that shares every untouched
dict with its input (copy-on-write per dict, records are frozen). The ECT is not here: it is derived (ect.py).
The blackboard's record types and its constraint index live in `governor.state.blackboard`; they are re-exported here.
`digest(state)` is sha256 of the canonical encoding, so two replicas, runs or versions compare in one line."""

from __future__ import annotations

import hashlib

import msgspec

from governor.state.blackboard import Lock, RepairRecord, RobotRecord, TaskRecord
from governor.codec import canonical_state
from governor.events import Params
from governor.model import BlackboardMode, CellBelief, Constraint, Node, NodeState, ResourceSpec, WorldSpec
from governor.proposals import Proposal, Verdict

__all__ = [
    "Lock",
    "Mission",
    "RepairRecord",
    "RobotRecord",
    "State",
    "TaskRecord",
    "decode_state",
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


class State(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """(F_t, B_t) at `version` (= number of events folded). Never mutate one outside `evolve.Draft`."""

    version: int = 0
    mission: Mission | None = None
    epoch: int = 0
    epoch_version: int = 0  # version at which the open epoch started (fences proposals made before it)
    tick: int = 0
    ended: bool = False
    # task forest F_t
    nodes: dict[str, Node] = {}
    roots: tuple[str, ...] = ()
    # governed blackboard B_t
    tasks: dict[str, TaskRecord] = {}
    robots: dict[str, RobotRecord] = {}
    resources: dict[str, ResourceSpec] = {}
    world: WorldSpec | None = None
    cells: dict[int, CellBelief] = {}
    blocked: dict[int, str] = {}
    sensed: dict[int, str] = {}  # cells a robot has observed free since the start (cell -> robot@tick)
    locks: dict[str, tuple[Lock, ...]] = {}
    proposals: dict[str, Proposal] = {}
    verifications: dict[str, Verdict] = {}
    rejections: dict[str, int] = {}
    constraints: dict[str, Constraint] = {}
    # governance bookkeeping
    committed: dict[str, int] = {}  # proposal id -> version of its commit (idempotency)
    repairs: dict[str, RepairRecord] = {}
    inputs_rejected: dict[str, int] = {}
    epochs: int = 0
    commits: int = 0
    progress_epoch: int = 0  # the last epoch in which something was committed or completed


def state_bytes(state: State) -> bytes:
    """Canonical encoding of a state (the snapshot format)."""
    return canonical_state(state)


def state_digest(state: State) -> str:
    """sha256 of the canonical encoding."""
    return hashlib.sha256(canonical_state(state)).hexdigest()


_STATE_DECODER = msgspec.json.Decoder(State)


def decode_state(data: bytes) -> State:
    """A state from its canonical encoding; msgspec errors on bad bytes."""
    return _STATE_DECODER.decode(data)


def node_counts(state: State) -> dict[str, int]:
    """How many executable nodes are in each node state (every state listed, zeros included)."""
    counts = {s.value: 0 for s in NodeState}
    for node in state.nodes.values():
        if node.executable:
            counts[node.state.value] += 1
    return counts
