"""What the governor service reports after each epoch, for a progress line: the state's counts (the one
definition, governor.state.counts), the mission's epoch cap and whether the mission has ended."""

from __future__ import annotations

from dataclasses import dataclass

from governor.state.counts import mission_counts
from governor.state.state import State


@dataclass
class Progress:
    """What the service reports after each epoch (for a progress line)."""

    epoch: int
    completed: int
    executable: int  # task nodes (governor.state.counts): surveys and scouts are not mission work
    commits: int
    rejections: int  # failed checks (summed over predicates), not rejected proposals
    lost: tuple[str, ...]
    max_epochs: int = 0
    ended: bool = False


def progress_of(s: State, lost: tuple[str, ...]) -> Progress:
    """The progress of the mission at state `s`, with the robots lost this epoch."""
    c = mission_counts(s)
    return Progress(epoch=c.epoch, completed=c.completed, executable=c.task_nodes, commits=c.commits,
                    rejections=c.failed_checks, lost=lost, max_epochs=s.mission.params.max_epochs,
                    ended=s.clock.ended)
