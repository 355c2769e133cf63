"""What the composition root hands the decision cycle (docs/design.md rule 11): a gate, proposal sources and a repair
source. The cycle knows them only by these shapes; planning lives in the sources, judging in the gate."""

from __future__ import annotations

from typing import Protocol

from governor.derive.cache import Derived
from governor.proposals import Proposal, Verdict
from governor.derive.scope import RepairScope
from governor.state.state import State

class Gate(Protocol):
    """A verifier: one Verdict per proposal against a state; `cache` is the cycle's Derived (it may ignore it)."""

    def __call__(self, proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict: ...


class ProposalSource(Protocol):
    """Anything that proposes assignments for the frontier (an allocator, an agentic planner, the surveys)."""

    name: str

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]: ...


class RepairSource(Protocol):
    """Proposes repairs inside a scope, and the deterministic fallback optimisation in the same scope."""

    def propose_repair(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]: ...

    def fallback(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]: ...
