"""A busy agent does not keep a stalled mission alive: the static-graph ablation stalls on the factory (nothing
grounds its hidden work), and the scripted agent, which commits a constraint or a diagnostic branch nearly every
epoch (robots then do those branches), no longer carries it to the epoch cap (before: 1,500 epochs, against 59
without the agent). The stall rule counts progress, not commits (governor/state/books.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from forestboard.app.agents import AgentSpec
from forestboard.app.session import run_mission
from governor.events import Committed, MissionEnded, decode_event
from ledger import MCAPStore


def _ending(path: str) -> tuple[MissionEnded, int]:
    """The mission's end, and how many commits the agent made."""
    with MCAPStore.open(path) as store:
        events = [decode_event(bytes(e.payload)) for e in store.read()]
    end = events[-1]
    assert isinstance(end, MissionEnded)
    return end, sum(1 for e in events if isinstance(e, Committed) and e.source == "agent")


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_busy_agent_does_not_keep_a_stalled_mission_alive(tmp_path: Path) -> None:
    alone = run_mission("factory", 42, "static-graph", ledger=tmp_path / "alone.mcap")
    busy = run_mission("factory", 42, "static-graph", ledger=tmp_path / "busy.mcap",
                       agent=AgentSpec(backend="scripted", source="agent", url=None, model="default"))
    end_alone, _ = _ending(alone.ledger)
    end_busy, agent_commits = _ending(busy.ledger)
    assert end_alone.reason.startswith("stalled") and end_busy.reason.startswith("stalled"), end_busy.reason
    assert agent_commits >= 20  # the agent was busy: its commits are on the ledger
    stall = 40  # Policy.stall_epochs
    assert end_busy.epoch < end_alone.epoch + stall  # it stalls as the mission does, not at the cap
