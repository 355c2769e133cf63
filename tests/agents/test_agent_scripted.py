"""The scripted agent in-process (memory bus, threads): deterministic, its every answer on the ledger, its wrong
proposals refused by the predicate they offend, per-source accounting and one proposal explained from the ledger."""

from __future__ import annotations

from typing import Any

import msgspec
import pytest

from agent_support import events, run_mission
from governor.events import AgentAnswered, Committed, EpochEnded, VerificationRecorded
from governor.messages import SourceAnswer, encode
from peers.sources.agent import AgentClient, read_reply, reply_schema
from peers.sources.agent_backends import ScriptedBackend
from peers.sources.noisy import EXPECTED_PREDICATE
from replay.sources import accounts, explain, explain_lines


def agent(bus: Any, mission: str) -> AgentClient:
    return AgentClient(bus, mission, "agent", ScriptedBackend(share=0.4))


@pytest.fixture(scope="module")
def ledger() -> list[Any]:
    return run_mission({"agent": agent})


def test_the_scripted_agent_gives_the_same_ledger_twice(ledger: list[Any]) -> None:
    again = run_mission({"agent": agent})
    assert [e.hash for e in again] == [e.hash for e in ledger]


def test_every_epoch_has_the_agents_answer_and_its_wrong_proposals_are_refused(ledger: list[Any]) -> None:
    evs = events(ledger)
    epochs = [e.epoch for e in evs if isinstance(e, EpochEnded)]
    said = [e for e in evs if isinstance(e, AgentAnswered)]
    assert [a.epoch for a in said] == epochs and {a.outcome for a in said} == {"ok"}
    verdicts = {e.verdict.proposal: e.verdict for e in evs if isinstance(e, VerificationRecorded)
                and e.source == "agent"}
    committed = {e.proposal for e in evs if isinstance(e, Committed) and e.source == "agent"}
    wrong = {p for p in verdicts if "-wrong-" in p}
    # a mistake is one against the view the agent was handed; two kinds can stop being one before they are judged,
    # and Ω then rightly passes them: an ignored lock (its holder finished and released it earlier in the epoch) and
    # a node started too soon (its running predecessor completed in the epoch's feedback, so it is ready now)
    assert wrong - committed and {p.split("-wrong-")[1] for p in wrong & committed} <= {"lock", "dep"}
    wrong -= committed
    # the predicate each mistake offends (a hallucinated node fails Ω_dep, a hallucinated robot Ω_cap)
    expected = {kind: {pred} for kind, pred in EXPECTED_PREDICATE.items()} | {"ghost": {"dep", "cap"}}
    for pid in wrong:
        kind = pid.split("-wrong-")[1]
        assert expected[kind] & set(verdicts[pid].failed()), (pid, verdicts[pid])
    kinds = {p.split("-")[3] for p in committed}
    assert {"assign", "diagnose", "constraint"} <= kinds


def test_accounting_and_explanation_come_from_the_ledger(ledger: list[Any]) -> None:
    evs = events(ledger)
    acc = accounts(evs)
    mine = acc["agent"]
    assert mine["proposed"] == len({p for a in evs if isinstance(a, AgentAnswered) for p in a.proposals})
    assert mine["committed"] == sum(1 for e in evs if isinstance(e, Committed) and e.source == "agent")
    assert mine["rejected"]["dep"] > 0 and mine["answers"] == {"ok": sum(isinstance(e, EpochEnded) for e in evs)}
    pid = next(p for a in evs if isinstance(a, AgentAnswered) for p in a.proposals if "-wrong-cap" in p)
    story = explain(evs, pid)
    assert story is not None and not story["committed"] and story["said"]["outcome"] == "ok"
    assert any(not c["ok"] and c["predicate"] == "cap" for v in story["verdicts"] for c in v["checks"])
    assert any("FAIL" in line and "cap" in line for line in explain_lines(story))
    assert explain(evs, "no-such-proposal") is None


def test_a_reply_is_read_strictly_and_never_raises() -> None:
    read = lambda text: read_reply(text, source="a", epoch=3, version=9)  # noqa: E731
    assert read("no json")[1] == "not-json"
    assert read('{"proposals": 5}')[1] == "schema"
    assert read("x" * 70_000)[1] == "oversize"
    ps, outcome, _ = read('```json\n{"proposals": [{"id": "p/1", "kind": "defer", "source": "b"}, {"kind": 1}]}\n```')
    assert outcome == "schema" and [(p.id, p.source, p.version) for p in ps] == [("a-e3-0-p_1", "a", 9)]
    assert "Proposal" in reply_schema()["$defs"]


def test_an_answer_without_a_model_record_keeps_its_bytes() -> None:
    assert encode(SourceAnswer(epoch=1)) == b'{"epoch":1,"proposals":[]}'
    assert msgspec.json.decode(encode(SourceAnswer(epoch=1)), type=SourceAnswer).said is msgspec.UNSET
