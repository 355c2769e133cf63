"""One epoch's inputs and working set, and the cycle's instrumentation.

Every step of close_epoch works on one `Epoch`: events are applied to its `Draft` as they are emitted, so each
check sees the state the previous events made, and the events kept are exactly those whose fold gives the final
state. An event that may not apply (a commit, a grounding, a constraint) is attempted on a fork of the draft and
kept only if it applied, so nothing is ever half-applied. `Stats` counts and times the cycle's own work on the
wall clock; it never enters an event. `t_propose` is the time the proposal sources the cycle calls (allocators,
an in-process agent, the repair source's repairs and fallback) spend generating proposals; it is excluded from
`t_decide` (and from `t_repair`), so decision time is the governor's own work for every method."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import msgspec

from governor.derive.cache import Derived
from governor.errors import GovernorError
from governor.events import AgentAnswered, Event, InputRejected
from governor.fold.draft import Draft
from governor.fold.evolve import apply
from governor.messages import Report
from governor.proposals import Proposal
from governor.state.state import State


class EpochInputs(msgspec.Struct, kw_only=True):
    """Everything the governor received for the open epoch: reports by the robot whose key they came on (already
    past the intake's arrival checks), robots found lost, the rejections already made, what the sources' models
    said (by source), other sources' proposals."""

    reports: Mapping[str, Report] = {}
    lost: tuple[str, ...] = ()
    rejected: tuple[InputRejected, ...] = ()
    answered: tuple[AgentAnswered, ...] = ()
    proposals: tuple[Proposal, ...] = ()
    tick_end: int | None = None


@dataclass
class Stats:
    """Instrumentation: counts and wall-clock seconds (never written to the ledger); `t_propose` is kept apart
    from `t_decide`."""

    epochs: int = 0
    candidates: int = 0
    commits: int = 0
    rejections: int = 0
    repairs: int = 0
    blocked: int = 0
    t_verify: float = 0.0
    t_ect: float = 0.0
    t_repair: float = 0.0
    t_decide: float = 0.0
    t_propose: float = 0.0
    rejected_by: dict[str, int] = field(default_factory=dict)
    # the decision time of each epoch (its open and its close), in epoch order: what p50 / p99 per epoch are of
    epoch_decide: list[float] = field(default_factory=list)


@dataclass
class Epoch:
    """Working set of one close_epoch call."""

    draft: Draft
    events: list[Event]
    epoch: int
    tick: int
    candidates: int = 0
    commits: int = 0
    rejections: int = 0
    refused: set[str] = field(default_factory=set)  # robots whose report was rejected (their bids go with it)
    derived: Derived | None = None  # the cycle's cache of values derived from states (governor.derive.cache)

    @classmethod
    def of(cls, state: State, derived: Derived | None = None) -> Epoch:
        """The working set for closing the epoch `state` is in."""
        return cls(draft=Draft(state), events=[], epoch=state.clock.epoch, tick=state.clock.tick, derived=derived)

    @property
    def state(self) -> State:
        """The state the events emitted so far produce."""
        return self.draft.state

    def emit(self, event: Event) -> None:
        """Apply `event` and keep it (it cannot fail here)."""
        apply(self.draft, event)
        self.events.append(event)

    def attempt(self, event: Event) -> GovernorError | None:
        """Apply an event on a fork of the draft; keep the fork only if it applied."""
        fork = Draft(self.draft.freeze())
        try:
            apply(fork, event)
        except GovernorError as err:
            return err
        self.draft = fork
        self.events.append(event)
        return None

    def reject(self, source: str, channel: str, reason: str) -> None:
        """Record a refused input of this epoch."""
        self.emit(InputRejected(epoch=self.epoch, source=source, channel=channel, reason=reason))
