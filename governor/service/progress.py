"""What the governor service reports after each epoch, for a progress line: counts read off the folded state."""

from __future__ import annotations

from dataclasses import dataclass

from governor.cycle import is_diagnostic
from governor.state.state import State


@dataclass
class Progress:
    """What the service reports after each epoch (for a progress line)."""

    epoch: int
    completed: int
    executable: int
    commits: int
    rejections: int
    lost: tuple[str, ...]


def progress_of(s: State, lost: tuple[str, ...]) -> Progress:
    """The progress of the mission at state `s`, with the robots lost this epoch."""
    execs = [n for n in s.forest.nodes.values() if n.executable and not is_diagnostic(n.id)]
    return Progress(epoch=s.clock.epoch, completed=sum(1 for n in execs if n.state.value == "completed"),
                    executable=len(execs), commits=s.books.commits, rejections=sum(s.board.rejections.values()),
                    lost=lost)
