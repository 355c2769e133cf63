"""A method's governance parts (docs/design.md rule 9): methods are configurations of one decision cycle, not forks.

Each swappable part is a mode: the gate (full Ω, the coarse baseline gate, none), the repair policy (bounded:
Eq. 12 over the affected scope; global: every unfinished node in scope; none: local release only), the forest
mode (evolving; static: no delayed-grounding refresh and no surveys) and the blackboard mode (governed; flat: no
ownership or lock records that anything checks — no ownership checks on reports, no proposal or verification
records, a frontier that keeps committed work not started and ignores locks (governor.derive.flatboard), and a second
assignment of active work written by the fold, not refused (governor.fold.board_delta); the mission declaration
carries the mode so that every fold applies the same rule: its type, `BlackboardMode`, is the declaration's, in
governor.model). A policy also says whether robots bid: a baseline's allocator is its only planner, so its cycle
takes no robot's bid as a candidate (the reports' feedback is recorded as for every method, and so is everything
else of the epoch's inputs). The modes are string-valued enums, so a Policy encodes to the same bytes as the plain
strings it was once written with, and it accepts those strings."""

from __future__ import annotations

import enum

import msgspec

from governor.model import BlackboardMode


class GateMode(enum.StrEnum):
    FULL = "full"
    COARSE = "coarse"
    NONE = "none"


class RepairMode(enum.StrEnum):
    BOUNDED = "bounded"
    GLOBAL = "global"
    NONE = "none"


class ForestMode(enum.StrEnum):
    EVOLVING = "evolving"
    STATIC = "static"


_MODES: dict[str, type[enum.StrEnum]] = {
    "gate": GateMode, "repair": RepairMode, "forest": ForestMode, "blackboard": BlackboardMode,
}


class Policy(msgspec.Struct, frozen=True, kw_only=True):
    """A method's governance parts; each mode may be given as its enum member or its string value."""

    name: str = "ours"
    gate: GateMode = GateMode.FULL
    repair: RepairMode = RepairMode.BOUNDED
    forest: ForestMode = ForestMode.EVOLVING
    blackboard: BlackboardMode = BlackboardMode.GOVERNED
    stall_epochs: int = 40  # end the mission after this many epochs without progress (Books.progress_epoch)
    surveys_per_epoch: int = 2  # bounded diagnostic branches inserted per epoch for ungrounded work
    robot_bids: bool = True  # False: robots' bids are not candidates (a baseline whose allocator is its planner)

    def __post_init__(self) -> None:
        """Turn each mode given by value into its member (ValueError names an unknown one)."""
        for attr, mode in _MODES.items():
            msgspec.structs.force_setattr(self, attr, mode(getattr(self, attr)))
