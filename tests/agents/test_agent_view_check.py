"""What the ledger says an agent was shown is the governor's finding: the governor rebuilds the view from its own
State at the epoch's opening, so a client that lies about its view digest, or states a view of another version,
gets a `view-mismatch` rejection and no AgentAnswered; the honest client's answer (control) is recorded."""

from __future__ import annotations

from typing import Any

import msgspec
import pytest

from agent_support import events, run_mission
from governor.events import AgentAnswered, EpochEnded, InputRejected
from peers.sources.agent import AgentClient
from peers.sources.agent_backends import ScriptedBackend
from peers.sources.source import Answer, SourceView

EPOCHS = 4


class LyingClient(AgentClient):
    """An agent client that alters what it says it was shown (`lie` rewrites the AgentSaid it would send)."""

    lie: Any = None

    def _propose(self, view: SourceView) -> Answer:
        got = super()._propose(view)
        assert got.said is not None
        return Answer(proposals=got.proposals, said=type(self).lie(got.said))


class ForgedDigest(LyingClient):
    lie = staticmethod(lambda said: msgspec.structs.replace(said, view_digest="0" * 64))


class StaleVersion(LyingClient):
    lie = staticmethod(lambda said: msgspec.structs.replace(said, version=said.version - 1))


def _ledger(client: type[AgentClient]) -> list[Any]:
    return events(run_mission({"agent": lambda bus, m: client(bus, m, "agent", ScriptedBackend())},
                              max_epochs=EPOCHS))


def _mismatches(evs: list[Any]) -> list[InputRejected]:
    return [e for e in evs if isinstance(e, InputRejected) and e.reason.startswith("view-mismatch")]


def test_the_honest_clients_answer_is_recorded_as_a_fact() -> None:
    evs = _ledger(AgentClient)
    epochs = [e.epoch for e in evs if isinstance(e, EpochEnded)]
    assert epochs and [a.epoch for a in evs if isinstance(a, AgentAnswered)] == epochs
    assert not _mismatches(evs)


@pytest.mark.parametrize("client,why", [(ForgedDigest, "the digest is not that of the view"),
                                        (StaleVersion, "view stated at version")], ids=["digest", "stale"])
def test_a_view_the_governor_did_not_build_is_a_rejected_answer(client: type[AgentClient], why: str) -> None:
    evs = _ledger(client)
    epochs = [e.epoch for e in evs if isinstance(e, EpochEnded)]
    refused = _mismatches(evs)
    assert epochs and [r.epoch for r in refused] == epochs
    assert all(r.source == "agent" and r.channel == "proposal" and why in r.reason for r in refused)
    assert not [e for e in evs if isinstance(e, AgentAnswered)]
